"""Rendering of the scheduling environments: the last round's schedule as a Gantt chart.

Both environments render one problem of the batch with
:func:`~hybridnet_rl.problem.gantt.draw_gantt` (lanes per agent, deadlines, waits, failures).
``rgb_array`` draws on matplotlib's Agg canvas (no display needed) and returns ``[H, W, 3]``
uint8; ``human`` draws into one pyplot window, redrawn at every call. Before the first step
the lanes are drawn empty. Rounds are numbered from 1, as the command line prints them.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase

#: The render modes of both environments.
RENDER_MODES: tuple[str, ...] = ("rgb_array", "human")


def check_render_mode(mode: str | None) -> None:
    """Refuse a render mode that is neither ``None`` nor one of :data:`RENDER_MODES`."""
    if mode is not None and mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {mode!r}")


def _draw(fig, state: TensorDictBase, action: torch.Tensor | None, index: int, rounds: int):
    from hybridnet_rl.problem.gantt import draw_gantt

    done = int(state["round"][index])
    ax = fig.add_subplot()
    if action is None:  # nothing scheduled yet: the empty lanes of the problem
        empty = torch.full_like(state["task_mask"][index], -1, dtype=torch.long)
        draw_gantt(state, index, torch.stack([empty, empty], -1), state, ax=ax)
        ax.set_title(f"problem {index}: round 1 of {rounds} not scheduled yet", fontsize=9)
    else:
        title = f"problem {index}: round {done} of {rounds}"
        draw_gantt(state, index, action[index], state, ax=ax, title=title)


def _size(state: TensorDictBase, index: int) -> tuple[float, float]:
    agents = int(state["agent_mask"][index].sum())
    return 11.0, 1.6 + 0.7 * agents


def gantt_frame(
    state: TensorDictBase, action: torch.Tensor | None, index: int = 0, rounds: int = 1
) -> np.ndarray:
    """The ``[H, W, 3]`` uint8 image of problem ``index``'s last round.

    Args:
        state: the env's output after the round (its problem keys and results), or after reset.
        action: the round's schedules ``[B, N, 2]`` (``None``: nothing scheduled yet).
        index: which problem of the batch.
        rounds: rounds per episode (for the title).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=_size(state, index), dpi=80)
    canvas = FigureCanvasAgg(fig)
    _draw(fig, state, action, index, rounds)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class GanttWindow:
    """The ``human`` mode: one pyplot window, redrawn at every :meth:`show`."""

    def __init__(self) -> None:
        self.figure = None

    def show(
        self, state: TensorDictBase, action: torch.Tensor | None, index: int, rounds: int
    ) -> None:
        import matplotlib.pyplot as plt

        if self.figure is None or not plt.fignum_exists(self.figure.number):
            self.figure = plt.figure(figsize=_size(state, index))
        self.figure.clf()
        _draw(self.figure, state, action, index, rounds)
        self.figure.canvas.draw_idle()
        if plt.get_backend().lower() != "agg":  # a window to update (Agg has none)
            plt.pause(0.001)

    def close(self) -> None:
        if self.figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self.figure)
            self.figure = None
