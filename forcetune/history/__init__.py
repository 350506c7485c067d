"""Force histories: what an effective force test or a prepared waveform asks of the rig.

:func:`load_history` reads ``f_des`` from CSV/NPZ/MAT, or a ground-motion record (PEER
``.AT2``, or a table of time and acceleration in g or m/s^2) turned into the effective
force ``f_des = -m a_g``, and prepares it for the rig: baseline correction, resampling to
the outer rate and tapered ends, each an explicit option reported in the result.

- :mod:`~forcetune.history.numbers`: strict number parsing of user text;
- :mod:`~forcetune.history.units`: units and their factors to SI;
- :mod:`~forcetune.history.sampled`: a record as read, and the uniform-clock check;
- :mod:`~forcetune.history.table`, :mod:`~forcetune.history.peer`: file formats;
- :mod:`~forcetune.history.conditioning`: baseline, resampling, taper;
- :mod:`~forcetune.history.effective_force`: ``-m a_g``;
- :mod:`~forcetune.history.kanai_tajimi`: the synthetic record bundled in ``data/``.
"""

from forcetune.history.conditioning import BASELINES, Step
from forcetune.history.force_history import ForceHistory
from forcetune.history.kanai_tajimi import BUNDLED, BUNDLED_NAME, KanaiTajimi
from forcetune.history.load import DEFAULT_TAPER_S, KINDS, load_history, read_record
from forcetune.history.sampled import Sampled
from forcetune.history.table import ColumnMap

__all__ = [
    "BASELINES",
    "BUNDLED",
    "BUNDLED_NAME",
    "DEFAULT_TAPER_S",
    "KINDS",
    "ColumnMap",
    "ForceHistory",
    "KanaiTajimi",
    "Sampled",
    "Step",
    "load_history",
    "read_record",
]
