"""recorder: explorer's records to MCAP (canonical, lossless) and Rerun ``.rrd``, and MCAP back.

The only package that imports mcap or rerun. Public interface:

- :class:`RunWriter` writes one run (``NAME.mcap`` + ``NAME.rrd``), crash-safe;
- :class:`BackgroundRunWriter` does the same in a child process (what ``explog run`` uses);
- :func:`read_log` reads a log back into :class:`LogData` (records equal bit for bit);
- :func:`replay_to_rrd` rebuilds a recording from the MCAP alone.

Channel names and the flush policy are documented in ``recorder/README.md``.
"""

from recorder.background import BackgroundRunWriter
from recorder.reader import ChannelInfo, LogData, read_log
from recorder.replay import replay_to_rrd
from recorder.writer import RunWriter

__all__ = [
    "BackgroundRunWriter",
    "ChannelInfo",
    "LogData",
    "RunWriter",
    "read_log",
    "replay_to_rrd",
]
