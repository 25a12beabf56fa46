"""Recording and sweeps: ``wetcloth record`` and the app's Record button.

A *variant* is one point of the product of the ``--vary`` lists. Each variant
is one job: a plain, picklable description (the validated scene dictionary,
the duration, the snapshot times, the camera). :func:`run_job` turns a job into
a :class:`Result` made only of data (rows, snapshots, PNG and USD bytes), built
from nothing but the job, so the same job gives the same numbers in this
process, in a local worker process or on a Dask worker. Only the parent
process writes files, each one whole or not at all (a temporary name in the
same folder, then :func:`os.replace`), so a sweep on a remote cluster needs no
shared file system and an interrupted run leaves no partial file under a
final name.

The package reads top-down: :mod:`.jobs` plans the variants, :mod:`.variant`
runs one (with :mod:`.usd` for its animated mesh), :mod:`.schedule` runs many,
:mod:`.output` writes their files, and :mod:`.live` and :mod:`.command` are
the two fronts (the app's Record button and ``wetcloth record``).

Output folder::

    DIR/comparison.png           rows = variants, columns = the --at times
    DIR/curves.png               gap volume, pocket pressure, pull force per variant
    DIR/summary.csv              one row per variant: its values and final observables
    DIR/<variant>/timeseries.csv one row per 1/60 s (the fields of `wetcloth run`)
    DIR/<variant>/mesh.usdc      the cloth, points time-sampled at 60 per second
    DIR/<variant>/frame_t<T>s.png a shaded frame at each --at time
"""

from .command import add_parser, cmd_record
from .jobs import (FRAME_PX, MAX_DURATION_S, Job, RecordError, check_duration, check_times, default_times, make_jobs,
                   parse_times, parse_vary, plan_variants, split_values)
from .live import record_simulation
from .output import NOT_IN_SUMMARY, prepare_out_dir, summary_rows, write_figures, write_variant
from .schedule import CONNECT_TIMEOUT_S, WorkerFailed, connect, run_jobs
from .usd import animated_mesh_bytes, time_codes
from .variant import Result, panel_caption, run_job

__all__ = ["add_parser", "cmd_record", "FRAME_PX", "MAX_DURATION_S", "Job", "RecordError", "check_duration",
           "check_times", "default_times", "make_jobs", "parse_times", "parse_vary", "plan_variants", "split_values",
           "record_simulation", "NOT_IN_SUMMARY", "prepare_out_dir", "summary_rows", "write_figures", "write_variant",
           "CONNECT_TIMEOUT_S", "WorkerFailed", "connect", "run_jobs", "animated_mesh_bytes", "time_codes", "Result",
           "panel_caption", "run_job"]
