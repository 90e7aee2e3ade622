"""The campaign's one progress bar (tqdm, on stderr): trials done, running, failed, time left;
one line per finished trial above it. ``quiet``: the lines only."""

from __future__ import annotations

import sys
from typing import Any

from ards.campaign.engine import Finished, Tally


def trial_line(tally: Tally, fin: Finished) -> str:
    r, j = fin.result, fin.job
    where = f"{j.cell}: " if j.cell != "this campaign" else ""
    if fin.error is not None:
        return (
            f"[{tally.done}/{tally.total}] {where}trial {j.index} seed {j.seed}: error after "
            f"{fin.attempts} attempts: {fin.error}"
        )
    retry = f" (attempt {fin.attempts})" if fin.attempts > 1 else ""
    return (
        f"[{tally.done}/{tally.total}] {where}trial {j.index} seed {j.seed}: "
        f"{r.get('outcome')} successful {r.get('successful')} detachable {r.get('detachable')} "
        f"{r.get('total_time_s', 0):.0f} s sim {r.get('wall_time_s', 0):.0f} s wall{retry}"
    )


class CampaignProgress:
    def __init__(self, total: int, initial: int, *, quiet: bool, desc: str = "campaign") -> None:
        self._bar: Any = None
        if not quiet:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total,
                initial=initial,
                desc=desc,
                unit="trial",
                file=sys.stderr,
                dynamic_ncols=True,
                miniters=0,  # update(0) redraws, at most every mininterval
                mininterval=0.5 if sys.stderr.isatty() else 30.0,  # a log file gets few lines
                bar_format="{desc}: {n_fmt}/{total_fmt} done |{bar}| {postfix} "
                "[{elapsed} elapsed, {remaining} left]",
            )

    def __call__(self, tally: Tally, fin: Finished | None) -> None:
        if fin is not None:
            line = trial_line(tally, fin)
            if self._bar is not None:
                self._bar.write(line, file=sys.stderr)
            else:
                print(line, file=sys.stderr, flush=True)
        if self._bar is not None:
            retried = f", retried {tally.retried}" if tally.retried else ""
            self._bar.set_postfix_str(
                f"running {tally.running}, failed {tally.failed}{retried}", refresh=False
            )
            self._bar.update(tally.done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
