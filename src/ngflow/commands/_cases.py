"""Geometry subcommands built from the case registry, shared by every command that takes a flow case.

Each registered case class (:data:`ngflow.cases.GEOMETRIES`) becomes a subcommand from its own facts:
``summary`` (help line), ``parameter_help`` (one ``--flag`` per parameter, required when the field has no
default), its ``wall_speed`` / ``wall_stress`` fields (the drive flags) and its ``material`` default. A case
with a required field that flags cannot give (e.g. ``StressField``'s stress field) is not offered. The
registry is read only when the command itself is parsed, so ``ngflow --help`` stays fast.
"""

from __future__ import annotations

__all__ = ["DRIVES", "defer", "offered", "add_geometries", "case_from_args"]

DRIVES = {"wall_speed": "driving wall speed (> 0)",
          "wall_stress": "driving wall shear stress S/P_wall (> mu_s)"}
_PREFIX = "case__"     # namespace attributes of the case's own parameters (never clash with the options)


def defer(parser, populate) -> None:
    """Make ``parser`` call ``populate(parser)`` once, just before it first parses or formats help."""
    base = type(parser)

    class _Deferred(base):
        def _populate(self):
            todo = self.__dict__.pop("_ngflow_populate", None)
            if todo is not None:
                todo(self)

        def parse_known_args(self, *args, **kwargs):
            self._populate()
            return super().parse_known_args(*args, **kwargs)

        def _parse_known_args2(self, *args, **kwargs):    # newer argparse may enter here
            self._populate()
            return super()._parse_known_args2(*args, **kwargs)

        def format_help(self):
            self._populate()
            return super().format_help()

        def format_usage(self):
            self._populate()
            return super().format_usage()

    _Deferred.__name__ = base.__name__
    _Deferred.plain_class = base
    parser.__class__ = _Deferred
    parser._ngflow_populate = populate


def offered(cls) -> bool:
    """Whether a case class can be given entirely by flags (its required fields are all parameters)."""
    import dataclasses

    if not dataclasses.is_dataclass(cls) or not cls.parameter_help:
        return False
    for f in dataclasses.fields(cls):
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and f.name not in cls.parameter_help and f.name not in DRIVES:
            return False
    return True


def add_geometries(p, add_options, *, description: str = "", drive_required: bool = True,
                   material_help: str = "") -> None:
    """Add one subcommand per offered case to ``p``; ``add_options(g, cls, drives)`` adds the command's own.

    ``drive_required``: a case with a single drive field without default must be given it (a steady solve
    needs its drive; a transient run may start from rest and be driven by gravity alone).
    """
    import dataclasses

    from .. import defaults
    from ..cases import GEOMETRIES
    from ..rheology import MATERIALS

    geo = p.add_subparsers(dest="geometry", metavar="GEOMETRY", parser_class=getattr(type(p), "plain_class", type(p)))
    geo.required = True
    for name, cls in GEOMETRIES.items():
        if not offered(cls):
            continue
        summary = cls.summary or name
        g = geo.add_parser(name, help=summary, description=f"{summary}{description}.")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for field_name, text in cls.parameter_help.items():
            f = fields[field_name]
            if f.default is not dataclasses.MISSING:
                kwargs = {"default": f.default}
            elif f.default_factory is not dataclasses.MISSING:
                kwargs = {"default": f.default_factory()}
            else:
                kwargs = {"required": True}
            g.add_argument(_flag(field_name), type=float, dest=_PREFIX + field_name, metavar=field_name.upper(),
                           help=text, **kwargs)
        drives = [d for d in DRIVES if d in fields]
        group = g.add_mutually_exclusive_group(required=True) if len(drives) == 2 else g
        for d in drives:
            required = drive_required and len(drives) == 1 and fields[d].default is dataclasses.MISSING
            group.add_argument(_flag(d), type=float, dest=_PREFIX + d, metavar=d.split("_")[1].upper(),
                               help=DRIVES[d], **({"required": True} if required else {}))
        if "material" in fields:
            # the case's own default material (an inclined layer's is the dynamic form's glass beads)
            default = fields["material"].default
            default = default if isinstance(default, str) else defaults.MATERIAL
            g.add_argument("--material", default=default, choices=sorted(MATERIALS),
                           help=f"material preset (default {default}){material_help}")
        add_options(g, cls, drives)


def _flag(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


def case_from_args(args):
    """The case the parsed ``args`` describe."""
    params = {k[len(_PREFIX):]: v for k, v in vars(args).items() if k.startswith(_PREFIX)}
    if getattr(args, "material", None) is not None:
        params["material"] = args.material
    return args.case_class(**params)
