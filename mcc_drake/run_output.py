"""The output folder of a run, written whole: a staging folder beside it, renamed into place.

A run writes into a hidden staging folder `.<name>.partial-XXXX` next to `--out` and, when the
run ends (completed, fell or stopped), renames it to `--out`. A failed or interrupted run
removes its staging folder (a killed process leaves only the hidden `.partial` folder, never a
folder that looks complete), and an existing run folder stays as it was until the new run has
ended; then it is replaced whole (rename, then removal of the old one). A folder that holds
anything a run does not write (other files, sub-folders) is never replaced: ConfigError.
"""

from __future__ import annotations

import functools
import inspect
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from mcc_drake.errors import ConfigError
from mcc_drake.models.tactile_layout import TACTILE_SHEETS

#: Names a run writes: a folder with nothing else in it is a run folder (replaceable).
RUN_SUFFIXES = (".json", ".npz", ".png", ".html", ".tmp")


def check_out_dir(out: str | Path) -> Path:
    """Refuse (ConfigError) an output folder that cannot be written or replaced, writing
    nothing: an empty name, a file, a folder with files a run does not write, or a parent
    that cannot be created or written."""
    if not str(out).strip():
        raise ConfigError("--out '': an empty folder name")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"output folder {path} is not writable: it is a file")
    if path.is_dir():
        foreign = sorted(p.name for p in path.iterdir()
                         if not (p.is_file() and p.suffix in RUN_SUFFIXES))
        if foreign:
            raise ConfigError(f"output folder {path} holds {', '.join(foreign[:3])}"
                              f"{' ...' if len(foreign) > 3 else ''}, which a run does not "
                              "write: not replacing it (choose another --out)")
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"output folder {path} is not writable: {ancestor} "
                          f"{'is not a folder' if not ancestor.is_dir() else 'is read-only'}")
    return path


class StagedOutput:
    """The staging folder of one run's output (see the module docstring)."""

    def __init__(self, out: str | Path) -> None:
        self.final = check_out_dir(out)
        try:
            self.final.parent.mkdir(parents=True, exist_ok=True)
            self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.partial-",
                                             dir=self.final.parent))
        except OSError as e:
            raise ConfigError(f"output folder {self.final} is not writable: {e}") from None

    def commit(self) -> Path:
        """Rename the staging folder to the output folder, replacing an old one whole."""
        old = None
        if self.final.exists():
            check_out_dir(self.final)  # nothing foreign appeared meanwhile
            old = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.old-",
                                        dir=self.final.parent))
            self.final.rename(old / "run")
        self.tmp.rename(self.final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return self.final

    def discard(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


def staged_output(func):
    """Decorator of a run function with an `out_dir` argument: the function writes into a
    staging folder, committed when it returns and discarded when it raises (also on
    KeyboardInterrupt). The result's out_dir is the final folder."""
    signature = inspect.signature(func)

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        out_dir = bound.arguments.get("out_dir")
        if out_dir is None:
            return func(*args, **kwargs)
        staged = StagedOutput(out_dir)
        bound.arguments["out_dir"] = staged.tmp
        try:
            result = func(*bound.args, **bound.kwargs)
        except BaseException:
            staged.discard()
            raise
        result.out_dir = staged.commit()
        return result

    return wrapper


class Progress:
    """Progress of a run over `total` control ticks: a tqdm bar on a terminal, else (a log, a
    pipe) a plain line at every 10 % so that captured output holds no carriage returns."""

    def __init__(self, total: int, duration: float, stream=None) -> None:
        import sys

        self.total, self.duration = total, duration
        self.stream = stream or sys.stderr
        self.done = 0
        self._next_line = 0.1
        self._bar = None
        if self.stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="tick", leave=False, dynamic_ncols=True,
                             file=self.stream)

    def tick(self, done: int, t: float, rtf: float | None = None) -> None:
        """`done` ticks of `total` are finished at sim time t [s]."""
        done = min(done, self.total)
        if self._bar is not None:
            if rtf is not None:
                self._bar.set_postfix_str(f"t={t:5.2f}s rtf={rtf:.2f}")
            self._bar.update(done - self.done)
        elif done >= self._next_line * self.total:
            extra = f", real-time factor {rtf:.2f}" if rtf is not None else ""
            print(f"  t = {t:.2f} s of {self.duration:.2f} s ({100 * done / self.total:.0f} %)"
                  f"{extra}", file=self.stream, flush=True)
            while self._next_line * self.total <= done:
                self._next_line += 0.1
        self.done = done

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


#: Live view (run --meshcat): frames at least this far apart in sim time and in wall time [s].
LIVE_PERIOD = 0.05
LIVE_WALL_PERIOD = 0.1


def make_recording(scenario, live_meshcat=None):
    """The run's recorder (its own Meshcat, not announced: it serves no live view), or with
    live_meshcat the live view drawn into that Meshcat."""
    import logging

    from mcc_drake.analysis.recording import MeshcatRecorder

    focus = focus_of(scenario)
    if live_meshcat is not None:
        return MeshcatRecorder(scenario.scene, scenario.scene_parameters(), meshcat=live_meshcat,
                               frame_period=LIVE_PERIOD, focus_W=focus, live=True)
    drake_log = logging.getLogger("drake")
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)  # "Meshcat listening at ...": not for this one
    try:
        return MeshcatRecorder(scenario.scene, scenario.scene_parameters(), focus_W=focus)
    finally:
        drake_log.setLevel(level)


def focus_of(scenario) -> np.ndarray | None:
    """The planned position [m] in W of the motion's first contact on a tactile limb (the
    limb a recording is about), None when the motion has none."""
    from mcc_drake.control.motion import load_motion

    spec = load_motion(scenario.motion_path()).spec
    for limb, ls in spec.limbs.items():
        if limb not in TACTILE_SHEETS:
            continue
        contacts = [ls.initial_contact] + [c.contact for c in ls.commands if c.action == "add"]
        for contact in contacts:
            if contact is not None:
                return np.asarray(contact.position, dtype=float)
    return None


def progress_bar(ticks: int, duration: float, enabled: bool):
    """run_output.Progress over `ticks` control ticks (steps + 1: both ends), or None."""
    from mcc_drake.run_output import Progress

    return Progress(ticks, duration) if enabled else None
