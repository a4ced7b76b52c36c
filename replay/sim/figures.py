"""Pictures and measured figures for ``docs/simulator.md``.

    python -m replay.sim.figures --out docs/img

Writes ``sim_frame.png`` (a rendered frame, its stereo depth and its labels), ``sim_world.png``
(terrain map and heightmap around a path), ``sim_spectrograms.png`` (one per terrain),
``sim_psd.png`` (mean log-PSD per terrain with spread), ``sim_slip_laws.png`` (laws and the slip
a traverse measured), ``sim_lighting.png`` (one scene under the three days' light), and
``sim_figures.json`` with the measured numbers the page quotes: a 1-s Welch-PSD SVM's
leave-one-log-out accuracy on simulated vibration, and a colour classifier's accuracy within
and across days. Everything is seeded; the same command gives the same numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agent.rover import TORTOISE
from replay.sim.world import TERRAIN_NAMES

CLASS_RGB = {0: (0.85, 0.80, 0.55), 1: (0.80, 0.35, 0.15), 2: (0.25, 0.55, 0.20), 255: (0.55, 0.75, 0.95)}


def _label_rgb(labels):
    out = np.zeros(labels.shape + (3,))
    for k, c in CLASS_RGB.items():
        out[labels == k] = c
    return out


def _scene(length_m, terrains, lighting, seed):
    from replay.sim.lighting import lighting_preset, shade_world
    from replay.sim.render import Renderer, make_camera
    from replay.sim.textures import albedo_grid, material_library
    from replay.sim.world import make_world

    rng = np.random.default_rng(seed)
    world = make_world(length_m, terrains, rng)
    albedo = albedo_grid(world.class_map, world.resolution_m, rng)
    light = lighting_preset(lighting) if isinstance(lighting, str) else lighting
    irr = shade_world(world.height_m, world.normals(), world.resolution_m, light)
    cam = make_camera(640, 480)
    return world, cam, Renderer(world, albedo, irr, material_library(), light, cam)


def _pose(world, x):
    from agent.rover import T_world_body_from_pose

    return T_world_body_from_pose(x, 0.0, float(world.height_at(x, 0.0)), 0.0, 0.0, 0.0)


def fig_frame(out: Path, seed: int):
    import matplotlib.pyplot as plt

    from replay.sim.rangenoise import corrupt_depth

    world, cam, rend = _scene(20.0, ["sand", "rock", "grass"], "sun", seed)
    seg = world.segments[1]
    x = max(seg[0] - 4.0, 0.0)
    f = rend.render(_pose(world, x), np.random.default_rng(seed))
    depth = corrupt_depth(f.depth_m, f.labels, cam.fx_px, np.random.default_rng(seed + 1))
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    ax[0].imshow(f.colour_rgb)
    ax[0].set_title(f"colour (sun), rover at x = {x:.1f} m")
    im = ax[1].imshow(depth, cmap="viridis", vmin=0, vmax=12)
    ax[1].set_title("stereo z-depth (m); white = no range")
    fig.colorbar(im, ax=ax[1], fraction=0.035)
    ax[2].imshow(_label_rgb(f.labels))
    ax[2].set_title("labels: sand / rock / grass / sky (255)")
    for a in ax:
        a.axis("off")
    fig.tight_layout()
    fig.savefig(out / "sim_frame.png", dpi=80)
    plt.close(fig)

    # world map
    fig, ax = plt.subplots(2, 1, figsize=(10, 10), sharex=True, constrained_layout=True)
    ext = [world.origin_xy_m[0], world.origin_xy_m[0] + world.shape[1] * world.resolution_m,
           world.origin_xy_m[1], world.origin_xy_m[1] + world.shape[0] * world.resolution_m]
    ax[0].imshow(_label_rgb(world.class_map[::4, ::4]), origin="lower", extent=ext)
    ax[0].plot([0, 20], [0, 0], "k--", lw=1)
    ax[0].set_title("terrain map (sand, rock, grass) and the 20 m path (dashed)")
    im = ax[1].imshow(world.height_m[::4, ::4], origin="lower", extent=ext, cmap="terrain")
    fig.colorbar(im, ax=ax[1], fraction=0.03, label="height (m)")
    ax[1].set_title("heightmap")
    ax[1].set_xlabel("world x (m)")
    for a in ax:
        a.set_ylabel("y (m)")
    fig.savefig(out / "sim_world.png", dpi=80)
    plt.close(fig)


def _vibration_logs(n_logs: int, length_m: float, seed: int):
    """(features, labels, log id) of 1-s windows from ``n_logs`` simulated traverses (no images)."""
    from scipy.signal import welch

    from replay.sim.motion import simulate_motion
    from replay.sim.vibration import VibrationSynth
    from replay.sim.world import make_world

    orders = [["sand", "rock", "grass"], ["rock", "grass", "sand"], ["grass", "sand", "rock"]]
    X, y, g, raw = [], [], [], {}
    fs = 44100
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(n_logs)):
        r = [np.random.default_rng(s) for s in ss.spawn(3)]
        world = make_world(length_m, orders[i % 3], r[0], ahead_m=2.0, half_width_m=2.0)
        traj = simulate_motion(world, TORTOISE, length_m, 0.03, r[1])
        synth = VibrationSynth(fs, traj, r[2])
        n_s = int(traj.duration_s)
        for start in range(0, n_s, 10):
            n = min(10, n_s - start)
            sig = synth.block(n * fs)
            _, p = welch(sig.reshape(n, fs), fs=fs, nperseg=2048, axis=-1)
            X.append(np.log(p[:, 1:558]))
            tt = start + np.arange(n) + 0.5
            y.append(np.rint(np.interp(tt, traj.t_s, traj.terrain)).astype(int))
            g.append(np.full(n, i))
            if i == 0:
                lab = np.interp(tt, traj.t_s, traj.terrain)
                for k in range(3):
                    if k not in raw and np.all(np.abs(lab - k) < 1e-9) and n == 10:
                        raw[k] = sig
    return np.concatenate(X), np.concatenate(y), np.concatenate(g), raw


def measure_vibration(n_logs: int = 6, length_m: float = 15.0, seed: int = 0):
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    X, y, g, raw = _vibration_logs(n_logs, length_m, seed)
    accs = []
    for test in range(n_logs):
        clf = make_pipeline(StandardScaler(), SVC(kernel="poly", degree=2)).fit(X[g != test], y[g != test])
        accs.append(float(np.mean(clf.predict(X[g == test]) == y[g == test])))
    return {"n_logs": n_logs, "length_m": length_m, "n_windows": int(len(y)), "per_log_accuracy": accs,
            "mean_accuracy": float(np.mean(accs)), "min_accuracy": float(np.min(accs)),
            "max_accuracy": float(np.max(accs))}, (X, y, raw)


def fig_vibration(out: Path, data):
    import matplotlib.pyplot as plt
    from scipy.signal import spectrogram

    X, y, raw = data
    fs = 44100
    fig, ax = plt.subplots(1, 3, figsize=(15, 4), sharey=True)
    for k in range(3):
        if k not in raw:
            continue
        f, t, S = spectrogram(raw[k], fs=fs, nperseg=1024, noverlap=512)
        m = f <= 12000
        ax[k].pcolormesh(t, f[m] / 1000, 10 * np.log10(S[m] + 1e-14), shading="auto", vmin=-110, vmax=-50, cmap="magma")
        ax[k].set_title(f"{TERRAIN_NAMES[k]} (10 s)")
        ax[k].set_xlabel("time (s)")
    ax[0].set_ylabel("frequency (kHz)")
    fig.tight_layout()
    fig.savefig(out / "sim_spectrograms.png", dpi=80)
    plt.close(fig)

    f = np.fft.rfftfreq(2048, 1 / fs)[1:558]
    fig, axp = plt.subplots(figsize=(9, 4.5))
    for k in range(3):
        Xk = X[y == k]
        if not len(Xk):
            continue
        mu, lo, hi = Xk.mean(0), np.percentile(Xk, 10, axis=0), np.percentile(Xk, 90, axis=0)
        axp.plot(f / 1000, mu, color=CLASS_RGB[k], label=TERRAIN_NAMES[k])
        axp.fill_between(f / 1000, lo, hi, color=CLASS_RGB[k], alpha=0.25)
    axp.set_xlabel("frequency (kHz)")
    axp.set_ylabel("log PSD (1-s Welch windows)")
    axp.set_title("vibration features per terrain: mean and 10-90 % band over all windows")
    axp.legend()
    fig.tight_layout()
    fig.savefig(out / "sim_psd.png", dpi=80)
    plt.close(fig)


def fig_slip(out: Path, seed: int):
    import matplotlib.pyplot as plt

    from replay.sim.motion import simulate_motion
    from replay.sim.slip import slip_mean
    from replay.sim.world import make_world

    fig, ax = plt.subplots(figsize=(8, 5))
    th = np.linspace(-5, 25, 301)
    for k in range(3):
        ax.plot(th, slip_mean(k, th), color=CLASS_RGB[k], lw=2.5, label=f"{TERRAIN_NAMES[k]} law")
    for i, ss in enumerate(np.random.SeedSequence(seed).spawn(3)):
        r = [np.random.default_rng(s) for s in ss.spawn(2)]
        order = [["sand", "rock", "grass"], ["rock", "grass", "sand"], ["grass", "sand", "rock"]][i]
        world = make_world(25.0, order, r[0], ahead_m=2.0, half_width_m=2.0)
        traj = simulate_motion(world, TORTOISE, 25.0, 0.03, r[1])
        sel = slice(None, None, 25)
        for k in range(3):
            m = traj.terrain[sel] == k
            ax.scatter(traj.slope_deg[sel][m], traj.slip[sel][m], s=4, color=CLASS_RGB[k], alpha=0.35)
    ax.set_xlabel("slope along the path (deg, uphill > 0)")
    ax.set_ylabel("slip ratio s = 1 - v / (r omega)")
    ax.set_title("slip-vs-slope laws (lines) and 1 Hz samples from three simulated 25 m traverses")
    ax.set_ylim(-0.02, 1.0)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "sim_slip_laws.png", dpi=80)
    plt.close(fig)


def measure_lighting(out: Path, seed: int):
    """Render one path under the preset's three days; colour classifier within and across days."""
    import matplotlib.pyplot as plt
    from sklearn.svm import LinearSVC

    from classifiers.colour import hsv_features
    from replay.sim.lighting import lighting_preset, vary_lighting

    day_sky = {1: "overcast", 2: "sun", 3: "hazy"}
    rng = np.random.default_rng(seed)
    lights = {d: vary_lighting(lighting_preset(s), rng) for d, s in day_sky.items()}
    frames = {}
    xs = (2.0, 6.0, 10.0, 14.0)
    for d, light in lights.items():
        world, cam, rend = _scene(16.0, ["sand", "rock", "grass"], light, seed)
        frames[d] = [rend.render(_pose(world, x), np.random.default_rng(seed + j)) for j, x in enumerate(xs)]

    def pixels(fs, which, n=4000):
        X, y = [], []
        for j in which:
            feats = hsv_features(fs[j].colour_rgb).reshape(-1, 4)
            lab = fs[j].labels.ravel()
            ok = np.nonzero(lab != 255)[0]
            pick = np.random.default_rng(j).choice(ok, size=min(n, ok.size), replace=False)
            X.append(feats[pick])
            y.append(lab[pick])
        return np.concatenate(X), np.concatenate(y)

    train_idx, test_idx = (0, 2), (1, 3)
    res = {}
    for d_train in lights:
        Xtr, ytr = pixels(frames[d_train], train_idx)
        clf = LinearSVC(C=1.0, max_iter=5000).fit(Xtr, ytr)
        for d_test in lights:
            Xte, yte = pixels(frames[d_test], test_idx)
            res[f"train_day{d_train}_test_day{d_test}"] = float(np.mean(clf.predict(Xte) == yte))
    same = np.mean([res[f"train_day{d}_test_day{d}"] for d in lights])
    other = np.mean([res[f"train_day{a}_test_day{b}"] for a in lights for b in lights if a != b])

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for i, d in enumerate(lights):
        ax[i].imshow(frames[d][1].colour_rgb)
        ax[i].set_title(f"day {d}: {day_sky[d]}")
        ax[i].axis("off")
    fig.tight_layout()
    fig.savefig(out / "sim_lighting.png", dpi=80)
    plt.close(fig)
    return {"pixel_colour_svm_accuracy": res, "mean_same_day": float(same), "mean_other_day": float(other),
            "lightings": {d: lights[d].to_dict() for d in lights}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m replay.sim.figures", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs/img", help="folder for the PNGs and sim_figures.json")
    parser.add_argument("--seed", type=int, default=0, help="seed for every figure")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    figures = {}
    fig_frame(out, args.seed)
    print("frame and world done", file=sys.stderr)
    vib, data = measure_vibration(seed=args.seed)
    figures["vibration_svm_leave_one_log_out"] = vib
    fig_vibration(out, data)
    print(f"vibration: {vib['mean_accuracy']:.3f} mean accuracy", file=sys.stderr)
    fig_slip(out, args.seed)
    figures["colour_across_days"] = measure_lighting(out, args.seed)
    (out / "sim_figures.json").write_text(json.dumps(figures, indent=2, sort_keys=True) + "\n")
    print(json.dumps({"vibration_mean_accuracy": vib["mean_accuracy"], "per_log": vib["per_log_accuracy"],
                      "colour_same_day": figures["colour_across_days"]["mean_same_day"],
                      "colour_other_day": figures["colour_across_days"]["mean_other_day"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
