"""The model file, format version 2: written atomically goal by goal, read one goal at a time.

A model file is a numpy ``.npz`` archive whose members are stored uncompressed (``npz``)::

    q.npy         (G, M) float32   goal-major Q-values: row i is goal i's value of every allowed
                                   move in the layout's CSR move order, one contiguous slice
    q_stay.npy    (G,)   float32   the value of staying at each goal (destination-bonus rewards)
    goals.npy     (G,)   int64     the location of each goal
    digests.npy   (G, 32) uint8    SHA-256 of each row of q.npy
    metadata.npy  (L,)   uint8     JSON: format, versions, the layout's spec and hash, rewards, slip,
                                   options, training, counts, written_at and the content hash (``meta``)

- ``meta``: what the metadata holds, the content hash over the whole model, the checks on read.
- ``reading``: ``ModelFile`` (checked on opening, rows read by offset and checked against their
  digests) and ``peek_model`` (the metadata, cheaply and unverified).
- ``writing``: ``ModelWriter``, which streams rows into a temporary file, reads it back and renames
  it over the target; the old model stays whatever goes wrong before the rename.
- ``paths``: which paths may be written (``check_target``, ``model_target``) and the temporary
  files of killed writers.
- ``signals``: SIGTERM handled like Ctrl-C, and both held back around the rename.
"""

from qroute.model.store.meta import FORMAT, FORMAT_VERSION, content_hash, model_metadata
from qroute.model.store.reading import ModelFile, peek_model
from qroute.model.store.signals import Interruption, interruption_error, interrupts_raised, signals_held
from qroute.model.store.targets import ModelTarget, check_target, model_target, remove_stale_temp_files
from qroute.model.store.writing import ModelWriter

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "Interruption",
    "ModelFile",
    "ModelTarget",
    "ModelWriter",
    "check_target",
    "content_hash",
    "interruption_error",
    "interrupts_raised",
    "model_metadata",
    "model_target",
    "peek_model",
    "remove_stale_temp_files",
    "signals_held",
]
