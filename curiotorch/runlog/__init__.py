"""Run folder (docs/train.md): ``runs/<name>/`` with config, trace, metrics, TensorBoard events, checkpoints.

Layout::

    runs/<name>/config.yaml          the resolved config
    runs/<name>/trace.csv.gz         one row per step and robot (see :meth:`Trace.write_csv`)
    runs/<name>/metrics.json         window histograms, reconfigurations, attention per phase
    runs/<name>/bifurcation.png      modified bifurcation diagram (+ bifurcation_r{b}.png when B > 1)
    runs/<name>/events.out.tfevents.*  TensorBoard
    runs/<name>/checkpoints/ckpt-<step>.pt, checkpoints/trace/seg-<start>-<end>.pt
    runs/<name>/set-aside-<n>/       what a resume that went back past a checkpoint would have overwritten

A file a resume finds bad is renamed ``*.corrupt`` (:func:`mark_corrupt`) and kept; nothing is deleted.

Every file is written atomically (temp file in the same folder, then ``os.replace``), so a run killed at any
moment leaves either the old or the new version, never a torn one. Checkpoints load with
``torch.load(weights_only=True)``.

The jobs, one module each: :mod:`.files` (atomic writes, run folders, corrupt files, set-aside),
:mod:`.trace` (the per-step rows and ``trace.csv.gz``), :mod:`.attention` (the attention stream),
:mod:`.checkpoints` and :mod:`.tensorboard_log` (the TensorBoard events). Their names are re-exported here.
"""

from curiotorch.runlog.attention import AttentionStream, _PhaseTrack
from curiotorch.runlog.checkpoints import Checkpoints
from curiotorch.runlog.files import (
    CorruptFileError,
    TraceGapError,
    atomic_torch_save,
    atomic_write_bytes,
    atomic_write_text,
    create_run_dir,
    mark_corrupt,
    run_name,
    set_aside,
    torch_load,
    write_json,
)
from curiotorch.runlog.tensorboard_log import TensorBoardLog
from curiotorch.runlog.trace import _KNOWN, _SEG, HEAVY_KEYS, LIGHT_KEYS, Trace, _CsvRows, _floats

__all__ = [
    "HEAVY_KEYS",
    "LIGHT_KEYS",
    "_KNOWN",
    "_SEG",
    "AttentionStream",
    "Checkpoints",
    "CorruptFileError",
    "TensorBoardLog",
    "Trace",
    "TraceGapError",
    "_CsvRows",
    "_PhaseTrack",
    "_floats",
    "atomic_torch_save",
    "atomic_write_bytes",
    "atomic_write_text",
    "create_run_dir",
    "mark_corrupt",
    "run_name",
    "set_aside",
    "torch_load",
    "write_json",
]
