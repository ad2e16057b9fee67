"""Input and output, one concern per module.

* :mod:`~ngflow.io.atomic` -- writes made whole or not at all;
* :mod:`~ngflow.io.text` -- reading text (UTF-8, a byte-order mark dropped, errors naming file and line);
* :mod:`~ngflow.io.toml` -- TOML in (errors naming the file) and out, key and type checks of parsed tables;
* :mod:`~ngflow.io.tables` -- numeric CSV tables: the reader of data files and the one CSV writer;
* :mod:`~ngflow.io.units` -- units of dimensional data and their conversion to the model's;
* :mod:`~ngflow.io.datasets` -- the data model (:class:`~ngflow.io.datasets.ProfileDataset`,
  :class:`~ngflow.io.datasets.MuIDataset`);
* :mod:`~ngflow.io.spec` -- the dataset format (CSV + TOML sidecar): read, build from keys, write.
"""

from .._lazy import lazy_namespace

_EXPORTS = {
    **dict.fromkeys(("write_atomic", "write_files", "write_folder", "current_umask"), ".atomic"),
    **dict.fromkeys(("read_dataset", "dataset_from_spec", "write_dataset"), ".spec"),
    **dict.fromkeys(("ProfileDataset", "MuIDataset"), ".datasets"),
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_namespace(__name__, _EXPORTS)
