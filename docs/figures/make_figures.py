"""Draw the documentation's figures (run from the repository root: ``python docs/figures/make_figures.py``).

``section_conventions.svg``: the deck section, the mean wind, the DOFs (y along wind, z upward, θ nose-up)
and the forces per unit length (D along wind, L upward, M nose-up) of ``jaxaero.conventions``, with the
instantaneous angle of attack of the quasi-steady models and the Simiu–Scanlan (h, L downward) variant.
"""

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Arc, FancyArrowPatch, Polygon

HERE = pathlib.Path(__file__).resolve().parent
plt.rcParams.update({"svg.fonttype": "none", "font.size": 11, "font.family": "DejaVu Sans"})


def arrow(ax, xy0, xy1, color, lw=2.0, **kw):
    ax.add_patch(FancyArrowPatch(xy0, xy1, arrowstyle="-|>", mutation_scale=16, lw=lw, color=color, **kw))


def curved(ax, centre, r, t0, t1, color, lw=2.0):
    """An arc from angle t0 to t1 (degrees
    t1 < t0: clockwise) with an arrow head at t1."""
    import math
    s = 1 if t1 > t0 else -1
    lo, hi = sorted((t0, t1 - 6 * s))
    ax.add_patch(Arc(centre, 2 * r, 2 * r, theta1=lo, theta2=hi, lw=lw, color=color))
    a, b = math.radians(t1 - 8 * s), math.radians(t1)
    p0 = (centre[0] + r * math.cos(a), centre[1] + r * math.sin(a))
    p1 = (centre[0] + r * math.cos(b), centre[1] + r * math.sin(b))
    arrow(ax, p0, p1, color, lw=lw)


def section_conventions(path):
    fig, ax = plt.subplots(figsize=(8.4, 4.2))
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_xlim(-5.2, 5.4)
    ax.set_ylim(-2.4, 2.9)
    deck = Polygon([(-3.0, 0.25), (-1.6, 0.45), (1.6, 0.45), (3.0, 0.25), (2.2, -0.45), (-2.2, -0.45)], closed=True,
                   fc="0.85", ec="0.25", lw=1.5)
    ax.add_patch(deck)
    ax.plot([-3.0, 3.0], [0, 0], "k:", lw=0.8)
    ax.annotate("", (3.0, -0.85), (-3.0, -0.85), arrowprops=dict(arrowstyle="<->", lw=0.8))
    ax.text(0, -1.1, "B (chord)", ha="center", va="top")
    ax.text(-2.9, 0.75, "leading edge", ha="center", fontsize=9, color="0.3")
    for yy in (1.5, 0.6, -0.3, -1.2):                       # mean wind from the left
        arrow(ax, (-5.1, yy), (-3.9, yy), "tab:blue", lw=1.4)
    ax.text(-4.5, 2.0, "U + u", color="tab:blue", ha="center")
    arrow(ax, (-4.6, -2.2), (-4.6, -1.6), "tab:blue", lw=1.4)
    ax.text(-4.45, -1.95, "w (upward)", color="tab:blue", va="center")
    # DOFs (green): y along wind, z upward, θ nose-up (leading edge up: clockwise with the wind from the left)
    arrow(ax, (0, 0), (1.3, 0), "tab:green")
    ax.text(1.35, 0.08, "y", color="tab:green", fontsize=13)
    arrow(ax, (0, 0), (0, 1.3), "tab:green")
    ax.text(0.08, 1.35, "z", color="tab:green", fontsize=13)
    curved(ax, (0, 0), 0.75, 240, 125, "tab:green")
    ax.text(-1.2, -0.75, "θ nose-up", color="tab:green", fontsize=11)
    # forces (red), drawn at the shear centre, offset for legibility
    arrow(ax, (3.4, 0.0), (4.6, 0.0), "tab:red")
    ax.text(4.7, 0.0, "D", color="tab:red", fontsize=13, va="center")
    arrow(ax, (0.0, 1.6), (0.0, 2.6), "tab:red")
    ax.text(0.12, 2.5, "L", color="tab:red", fontsize=13)
    curved(ax, (0, 0), 2.0, 215, 140, "tab:red")
    ax.text(-1.95, 1.45, "M", color="tab:red", fontsize=13)
    ax.text(3.2, 2.5, "jaxaero (internal): q = (y, z, θ),\nF = (D, L, M) per unit length",
            fontsize=9, va="top")
    ax.text(3.2, 1.8, "ψ = α0 + θ + atan2(w − ż + b*θ̇, U + u − ẏ)\n(D10 eq. 4, b* = B/2)",
            fontsize=8, va="top", color="0.3")
    ax.text(3.2, -1.4, "Simiu–Scanlan tables: h and L\npositive downward (h = −z)", fontsize=9, va="top",
            color="0.3")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    section_conventions(HERE / "section_conventions.svg")
    print("wrote", HERE / "section_conventions.svg")
