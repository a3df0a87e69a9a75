"""Result 3: learning, points per episode (paper appendix figure fig:MS_8)."""

from __future__ import annotations

import numpy as np

from ..figures import label_axes, png_bytes, pyplot
from ..section import Figure, Results, Section

__all__ = ["SECTION"]


def draw(results: Results) -> bytes:
    plt = pyplot()
    lc = results["learning"]
    fig, ax = plt.subplots(figsize=(8, 4))
    pts = np.array(lc["points_agent0"])
    ep = np.arange(pts.size)
    jitter = np.random.default_rng(0).uniform(-0.12, 0.12, pts.size)  # display only
    ax.scatter(ep, pts + jitter, s=2, color="tab:blue", alpha=0.25, label="agent 0, each episode")
    starts = np.array(lc["block_episodes"]) + lc["block"] / 2
    blocks = np.array(lc["block_fraction_by_points"]["4"])
    means = [np.mean(lc["mean_points"][s : s + lc["block"]]) for s in lc["block_episodes"]]
    ax.plot(starts, means, color="k", lw=1.5, label=f"mean of {lc['n_agents']} agents (blocks)")
    ax.plot(starts, 4 * blocks, color="tab:orange", lw=1, label="4 x fraction of 4-point episodes")
    e = lc["epsilon_below_001_episode"]
    if e >= 0:
        ax.axvline(e, color="k", ls="--", lw=1, label=f"epsilon < 0.01 (episode {e})")
    ax.axvline(
        lc["paper_epsilon_below_001_episode"],
        color="tab:red",
        ls=":",
        lw=1,
        label="paper: epsilon < 0.01 (~650)",
    )
    ax.set_xlim(0, pts.size)
    ax.set_ylim(-0.3, 4.3)
    label_axes(ax, "episode", "performance [points]", "Points per episode", legend="lower right")
    return png_bytes(fig)


def body(results: Results) -> str:
    lc = results["learning"]
    return (
        f"<p>{lc['n_agents']} agents x {lc['n_episodes']} episodes. From episode "
        f"{lc['first_episode']} on: mean points {lc['late_mean_points']:.3f}, 4-point episodes "
        f"{lc['late_fraction_4']:.3f}; first block of {lc['block']} episodes with mean points "
        f'>= 3.5: episode {lc["first_block_mean_ge_3_5"]} (paper: "after around 1000 '
        'episodes the agent already knows the correct sequence").</p>'
        "<p class='note'>epsilon decays per time step (0.3 x 0.9995^t &lt; 0.01 after 6802 "
        f"steps), so the episode where it falls below 0.01 (here "
        f"{lc['epsilon_below_001_episode']}, paper ~650) is set by the length of the "
        f"exploring episodes: here {lc['mean_steps_per_episode_before_epsilon_001']:.1f} steps "
        f"on average, the paper's 650 implies {lc['paper_implied_steps_per_episode']:.1f}. "
        "Our agents cannot idle in Init (the third consecutive Wait there fails the episode, "
        "docs/time-to-action.md) and fail early more often while exploring.</p>"
    )


_CAPTION = (
    "Points (0-4, paper table tab:points) of agent 0 in every episode (dots, jittered "
    "vertically for display) and the mean of all agents per block of episodes; dashed: "
    "the episode from which epsilon < 0.01."
)


SECTION = Section(
    "3. Learning",
    body,
    Figure(
        "learning", "Learning: points per episode (paper appendix figure fig:MS_8)", _CAPTION, draw
    ),
)
