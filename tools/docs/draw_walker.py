# Draws docs/img/max.png, the README picture of the walker, from sim/config/max.toml.
# Run from the repository root: .venv/bin/python tools/docs/draw_walker.py
import math, tomllib
import matplotlib; matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Arc, Circle
p = tomllib.load(open("sim/config/max.toml", "rb"))
th, sh, body = p["thigh"]["length_m"], p["shank"]["length_m"], p["body"]["length_m"]
R, off = p["foot"]["radius_m"], p["foot"]["forward_offset_m"]
stance, swing, knee = -0.27, 0.42, 0.75
H = (th + sh) * math.cos(stance)          # hip height above floor (straight stance leg)
hip = (0.0, H)
def leg(a, k):
    kn = (hip[0] + math.sin(a) * th, hip[1] - math.cos(a) * th)
    b = a - k
    an = (kn[0] + math.sin(b) * sh, kn[1] - math.cos(b) * sh)
    return kn, an, b
fig, ax = plt.subplots(figsize=(6.4, 6.0), dpi=100)
ax.plot([-0.55, 0.55], [0, 0], color="#777", lw=2)
for x in [i * 0.05 - 0.55 for i in range(22)]:
    ax.plot([x, x - 0.02], [0, -0.02], color="#aaa", lw=1)
for a, k, col, name in [(stance, 0.0, "#e07b1a", "inner leg (stance, knee latched)"),
                         (swing, knee, "#1f6fb4", "outer leg (swing, latch released)")]:
    kn, an, b = leg(a, k)
    ax.plot([hip[0], kn[0], an[0]], [hip[1], kn[1], an[1]], color=col, lw=7, solid_capstyle="round")
    # arc foot: centre R up the shank axis from the sole, `off` forward
    cx = an[0] - math.sin(b) * R + math.cos(b) * off
    cy = an[1] + math.cos(b) * R + math.sin(b) * off
    ts = [b + math.radians(d) for d in range(-14, 15, 2)]
    ax.plot([cx + math.sin(t) * R for t in ts], [cy - math.cos(t) * R for t in ts], color=col, lw=5)
    ax.annotate(name, (kn[0], kn[1]), xytext=(kn[0] + (0.06 if a > 0 else -0.48), kn[1] + 0.02), fontsize=9)
psi = (stance + swing) / 2
top = (hip[0] + math.sin(psi) * body, hip[1] + math.cos(psi) * body)
aux = (hip[0] + math.sin(psi) * 0.12, hip[1] + math.cos(psi) * 0.12)
ax.plot([hip[0], top[0]], [hip[1], top[1]], color="#333", lw=11, solid_capstyle="round")
for c, r in [(hip, 0.022), (aux, 0.015)]:
    ax.add_patch(Circle(c, r, facecolor="white", edgecolor="#333", lw=2, zorder=5))
ax.plot([hip[0] - 0.022, aux[0] - 0.015], [hip[1], aux[1]], ls="--", color="#999", lw=1.5)
ax.plot([hip[0] + 0.022, aux[0] + 0.015], [hip[1], aux[1]], ls="--", color="#999", lw=1.5)
m_top = (hip[0] + math.sin(psi) * 0.26 + 0.06, hip[1] + 0.25)
m_leg = (hip[0] + math.sin(swing) * 0.10, hip[1] - math.cos(swing) * 0.10)
ax.plot([m_top[0], m_leg[0]], [m_top[1], m_leg[1]], color="#2a9d4a", lw=4)
ax.annotate("upper body 8 kg, held at the\nbisector of the legs", top, xytext=(top[0] + 0.05, top[1] - 0.02), fontsize=9)
ax.annotate("auxiliary axle + chains\n(bisecting hip)", aux, xytext=(aux[0] - 0.5, aux[1] + 0.05), fontsize=9)
ax.annotate("McKibben hip muscle (CO$_2$)", m_top, xytext=(m_top[0] + 0.04, m_top[1] - 0.08), fontsize=9, color="#2a9d4a")
ax.annotate("arc foot r = %.2f m\n+ foot switch" % R, (0.2, 0.0), xytext=(0.17, 0.05), fontsize=9)
ax.set_aspect("equal"); ax.set_xlim(-0.55, 0.6); ax.set_ylim(-0.05, 1.15); ax.axis("off")
ax.set_title("Max: five-link 2-D model (body, two thighs, two shanks)", fontsize=10)
fig.tight_layout(); fig.savefig("docs/img/max.png"); print("saved")
