"""The evaluation that training is judged by: a deterministic pass over every training clip.

The per-rollout episode statistics are biased toward short episodes (a rollout of 32 steps
sees many short failures and few long successes), so they hide progress and invent it. Every
``EvalConfig.every`` iterations the trainer instead plays each training clip once from its
first frame with the deterministic policy, exactly as ``python -m farm_warp.evaluate`` does,
and reports the paper's numbers: success (global MPJPE never above 0.5 m), MPJPE_g and
MPJPE_l over the successful clips, plus the all-clip means and the surviving share of frames.

The same pass re-weights episode sampling toward the clips that fail (as PHC and FARM do):
a clip's weight is ``min_weight + (1 - survived share)``, times its library weight.
"""

from __future__ import annotations

import numpy as np

from farm_warp.evaluation.rollout import ClipEvaluator, ClipResult
from farm_warp.training.config import EvalConfig


class TrainingMonitor:
    def __init__(self, cfg: EvalConfig, evaluator: ClipEvaluator, library_weights: np.ndarray):
        self.cfg = cfg
        self.evaluator = evaluator
        self.library_weights = np.asarray(library_weights, dtype=np.float64)
        self.results: list[ClipResult] = []

    def evaluate(self, policy, speed: float = 1.0) -> dict[str, float]:
        self.results = self.evaluator.run(policy, speed=speed)
        return summary_values(self.results)

    def clip_weights(self) -> np.ndarray:
        """Sampling weights after the last pass: failing clips (and long unsolved tails) more often."""
        if not self.results:
            return self.library_weights.copy()
        survived = np.array([r.survived_share for r in self.results])
        return self.library_weights * (self.cfg.min_weight + (1.0 - np.clip(survived, 0.0, 1.0)))


def summary_values(results: list[ClipResult]) -> dict[str, float]:
    """The pass as log values (``eval/*``); MPJPE in mm, success as a fraction in [0, 1]."""
    ok = [r for r in results if r.success]
    values = {
        "eval/success": len(ok) / max(len(results), 1),
        "eval/clips_failed": float(len(results) - len(ok)),
        "eval/survived_share": float(np.mean([r.survived_share for r in results])),
        "eval/mpjpe_g_all_mm": float(np.mean([r.mpjpe_g for r in results])),
        "eval/mpjpe_l_all_mm": float(np.mean([r.mpjpe_l for r in results])),
    }
    # Over successful clips, as the paper reports; absent (not NaN) while no clip succeeds.
    if ok:
        values["eval/mpjpe_g_mm"] = float(np.mean([r.mpjpe_g for r in ok]))
        values["eval/mpjpe_l_mm"] = float(np.mean([r.mpjpe_l for r in ok]))
    return values


def score(values: dict[str, float]) -> tuple[float, float]:
    """Order of merit for the best checkpoint: success first, then the lower all-clip MPJPE_g."""
    return values["eval/success"], -values["eval/mpjpe_g_all_mm"]
