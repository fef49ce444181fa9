"""A run's log, for every trainer: TensorBoard scalars (tb/), metrics.jsonl (one row per epoch)
and the progress bar.  On a resume both files are cut back to the checkpoint's step, so a
resumed run's curves are an uninterrupted run's."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from skillswitch import jsonio
from skillswitch.npzio import write_text_atomic


def _summary_writer_class():
    """tensorboardX's SummaryWriter, imported without torch: tensorboardX imports torch whenever it is
    installed (it is, with the `dev` extra, for Stable-Baselines3) only to accept torch tensors, and
    that import costs every training process ~3 s.  We log floats; a later `import torch` works."""
    if "tensorboardX" in sys.modules or "torch" in sys.modules:
        from tensorboardX import SummaryWriter
        return SummaryWriter
    sys.modules["torch"] = None   # `import torch` raises ImportError while tensorboardX is imported
    try:
        from tensorboardX import SummaryWriter
    finally:
        del sys.modules["torch"]
    return SummaryWriter


class RunLog:
    """Rows keyed by `step_name` (SAC: "env_steps"; the estimator: "epoch"), the step they are
    logged at in TensorBoard; the bar counts `unit`s of that step up to `total`."""

    def __init__(self, out: Path, step_name: str, step: int, resume: bool, total: int, unit: str, desc: str,
                 progress_bar: bool = True, position: int = 0):
        from tqdm import tqdm

        SummaryWriter = _summary_writer_class()

        self.step_name = step_name
        self.writer = SummaryWriter(str(out / "tb"), purge_step=step if resume else None)
        self.path = out / "metrics.jsonl"
        rows = [json.loads(line) for line in self.path.read_text().splitlines()] if resume and self.path.exists() else []
        write_text_atomic(self.path, "".join(jsonio.dumps(r) + "\n" for r in rows if r[step_name] <= step))
        self.bar = tqdm(total=total, initial=step, unit=unit, disable=not progress_bar, dynamic_ncols=True,
                        desc=desc, position=position)

    def write(self, step: int, fields: dict, summary: dict) -> None:
        """One row: `{step_name: step, **fields, **summary}`; the summary's scalars to TensorBoard too."""
        for k, v in summary.items():
            self.writer.add_scalar(k, v, step)
        self.writer.flush()
        with open(self.path, "a") as f:
            f.write(jsonio.dumps({self.step_name: step, **fields, **summary}) + "\n")

    def close(self) -> None:
        self.bar.close()
        self.writer.close()
