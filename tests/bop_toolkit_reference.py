"""The small export and fixed hypotheses scored once by the real bop_toolkit, for tests/test_bop.py.

``make_case(folder)`` builds them (the test regenerates them the same way);
``python tests/bop_toolkit_reference.py BOP_TOOLKIT PYTHON`` builds them, registers the export
with a bop_toolkit checkout (the lines ``binsim export-bop`` writes to
``bop_toolkit_dataset_params.txt``), runs its ``scripts/eval_bop19_pose.py`` with that Python
and writes the scores, the per-pair MSSD and MSPD errors and their provenance to
``bop_toolkit_reference.json`` beside this file. Nothing of bop_toolkit's code is used by binsim.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "bop_toolkit_reference.json"
NAME = "binref"
# Two 640x512 scenes of five parts (conrods, with a flip symmetry, and pipes, with a continuous
# one and a flip), the default (noisy) sensor, so the test depth differs from the rendered one.
# The parts are placed, not dropped (FixedPile): the case does not change when the physics does.
SETS = ["camera.width=640", "camera.height=512", "camera.fx=825", "camera.fy=825", "camera.cx=319.5",
        "camera.cy=255.5", "count=[5, 5]", "seed=5"]
PARTS = ("conrod", "pipe")
SCENES = 2
GENERATE = (f"binsim generate {' '.join('--object ' + p for p in PARTS)} --scenes {SCENES} "
            f"{' '.join('--set ' + s for s in SETS)} --out {NAME}.h5 with tests/bop_toolkit_reference.py's "
            f"FixedPile in place of binsim.simulate.Pile; binsim export-bop {NAME}.h5 {NAME}")


class FixedPile:
    """Stands in for ``binsim.simulate.Pile``: the parts at poses drawn from the scene's generator, overlapping
    in the image at different heights (occlusions) and intersecting at will; no physics."""

    n_dropped, settle_steps, settled = 0, 0, True

    def __init__(self, models, rng):
        self.models, self.ids = list(models), list(range(len(models)))
        self._poses = np.tile(np.eye(4), (len(models), 1, 1))
        self._poses[:, :3, :3] = Rotation.random(len(models), random_state=rng.integers(1 << 31)).as_matrix()
        self._poses[:, :3, 3] = np.c_[rng.uniform(-0.09, 0.09, (len(models), 2)), 0.04 + 0.03 * np.arange(len(models))]

    @classmethod
    def drop(cls, models, layout, bin_cfg, table_cfg, physics_cfg, rng, bin_mesh=None):
        return cls(models, rng)

    def poses(self):
        return self._poses.copy()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def make_case(folder):
    """The dataset, its BOP export and the hypotheses' CSV in ``folder``: (h5, export root, CSV path)."""
    from binsim import config, generate
    from binsim.bop_write import export
    from binsim.objects import load_object

    folder = Path(folder)
    h5, root = folder / f"{NAME}.h5", folder / NAME
    setup = generate.make_setup(config.resolve(None, SETS), [load_object(p, n_points=500) for p in PARTS])
    real, generate.simulate.Pile = generate.simulate.Pile, FixedPile
    try:
        generate.generate(setup, h5, SCENES)  # one worker: in this process, with FixedPile
    finally:
        generate.simulate.Pile = real
    export(h5, root)
    csv = folder / f"ref_{NAME}-test.csv"
    write_hypotheses(h5, csv)
    return h5, root, csv


def write_hypotheses(h5, csv, seed=0):
    """Fixed hypotheses: per instance an exact pose and perturbed ones spread over the thresholds, plus
    false positives, with random scores; written as a BOP results CSV."""
    from binsim import dataset
    from evaluate import results

    rng = np.random.default_rng(seed)
    rows = []
    with dataset.open(h5) as data:
        ids, images = results.dataset_ids(data)
        for i in range(len(data)):
            scene = data[i]
            poses = []
            for name, T in zip(scene.gt_object, scene.gt_T_camera_object):
                for angle, shift in ((0.0, 0.0), (2.0, 2.0), (6.0, 6.0), (12.0, 12.0), (25.0, 30.0)):
                    if rng.random() < 0.3:  # not every instance gets every perturbation
                        continue
                    E = T.copy()
                    E[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) / np.sqrt(3) * np.radians(angle)).as_matrix() \
                        @ T[:3, :3]
                    E[:3, 3] += rng.normal(size=3) / np.sqrt(3) * shift * 1e-3
                    poses.append((name, E))
            for _ in range(3):  # false positives near the pile
                name = scene.gt_object[rng.integers(len(scene.gt_object))]
                E = scene.gt_T_camera_object[rng.integers(len(scene.gt_object))].copy()
                E[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
                E[:3, 3] += rng.uniform(-0.08, 0.08, 3) * [1, 1, 0.2]
                poses.append((name, E))
            rows += [{"scene_id": images[i][0], "im_id": images[i][1], "obj_id": ids[name],
                      "score": float(rng.random()), "T": E, "time": 1.0} for name, E in poses]
    results.write_bop_csv(csv, rows)


def register(toolkit, entry):
    """Insert an export's ``bop_toolkit_dataset_params.txt`` lines into a (pristine) bop_toolkit checkout."""
    chunks = [c.strip("\n") for c in entry.split("\n\n")[1:]]
    model, split, deltas = ([line for line in c.splitlines() if not line.startswith("#")] for c in chunks)
    params = toolkit / "bop_toolkit_lib" / "dataset_params.py"
    script = toolkit / "scripts" / "eval_bop19_pose.py"
    text = params.read_text()
    if f'"{NAME}"' in text + script.read_text():
        raise SystemExit(f"{toolkit} has {NAME!r} registered already: use a fresh checkout")
    text = text.replace('        "lmo": [1, 5, 6, 8, 9, 10, 11, 12],\n',
                        '        "lmo": [1, 5, 6, 8, 9, 10, 11, 12],\n' + model[0] + "\n")
    text = text.replace('        "lmo": [10, 11],\n', '        "lmo": [10, 11],\n' + model[1] + "\n")
    text = text.replace('    # T-LESS.\n    elif dataset_name == "tless":',
                        "\n".join(split) + '\n    # T-LESS.\n    elif dataset_name == "tless":')
    params.write_text(text)
    script.write_text(script.read_text().replace('                "lmo": 15,\n',
                                                 '                "lmo": 15,\n' + deltas[0] + "\n", 1))


def main(toolkit, python):
    toolkit = Path(toolkit).resolve()
    work = Path(os.environ.get("TMPDIR", "/tmp")) / "binsim_bop_reference"
    subprocess.run(["rm", "-rf", str(work)], check=True)
    (work / "datasets").mkdir(parents=True)
    h5, root, csv = make_case(work / "datasets")
    register(toolkit, (root / "bop_toolkit_dataset_params.txt").read_text())
    env = {**os.environ, "BOP_PATH": str(work / "datasets"), "BOP_RESULTS_PATH": str(csv.parent),
           "BOP_EVAL_PATH": str(work / "eval"), "EGL_PLATFORM": "surfaceless",
           "PATH": f"{Path(python).parent}:{os.environ['PATH']}"}  # its scripts call "python"
    command = [python, str(toolkit / "scripts" / "eval_bop19_pose.py"), "--renderer_type", "vispy",
               "--result_filenames", csv.name, "--results_path", str(csv.parent),
               "--eval_path", str(work / "eval"), "--num_workers", "1"]
    subprocess.run(command, env=env, check=True)
    result = work / "eval" / csv.stem
    scores = json.loads((result / "scores_bop19.json").read_text())
    errors = {}
    for kind in ("mssd", "mspd"):
        for path in sorted((result / f"error={kind}_ntop=-1").glob("errors_*.json")):
            for e in json.loads(path.read_text()):
                errors.setdefault(kind, []).append([e["scene_id"], e["im_id"], e["obj_id"], e["est_id"],
                                                    {str(g): v[0] for g, v in e["errors"].items()}])
    commit = subprocess.run(["git", "-C", str(toolkit), "rev-parse", "HEAD"], capture_output=True, text=True)
    REFERENCE.write_text(json.dumps({
        "provenance": {
            "bop_toolkit_commit": commit.stdout.strip() or os.environ.get("BOP_TOOLKIT_COMMIT", "unknown"),
            "command": " ".join(["python", "scripts/eval_bop19_pose.py", *command[2:]]),
            "renderer": "bop_toolkit's vispy renderer, EGL surfaceless (Mesa llvmpipe)",
            "dataset": GENERATE + "; hypotheses: tests/bop_toolkit_reference.py write_hypotheses, seed 0",
            "registered": "the lines of the export's bop_toolkit_dataset_params.txt (register())",
        },
        "scene_gt_sha256": scene_gt_digest(root),
        "scores": {k: scores[k] for k in ("bop19_average_recall_vsd", "bop19_average_recall_mssd",
                                          "bop19_average_recall_mspd", "bop19_average_recall")},
        "errors": errors,
    }, indent=1) + "\n")
    print(json.dumps(scores, indent=1))


def scene_gt_digest(root):
    """SHA-256 of the export's ground-truth poses and test targets (what MSSD, MSPD and the counts depend on):
    the test's regenerated export must be the one bop_toolkit scored."""
    import hashlib

    h = hashlib.sha256()
    for path in [*sorted(Path(root).glob("test/*/scene_gt.json")), Path(root) / "test_targets_bop19.json"]:
        h.update(path.read_bytes())
    return h.hexdigest()


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    main(*sys.argv[1:3])
