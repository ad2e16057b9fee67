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

from .atomic import current_umask, write_atomic, write_files, write_folder

__all__ = ["write_atomic", "write_files", "write_folder", "current_umask"]
