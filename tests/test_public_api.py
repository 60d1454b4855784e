import subprocess
import sys

import pdts


def test_all_names_import():
    for name in pdts.__all__:
        assert getattr(pdts, name) is not None, name


def test_import_has_no_heavy_or_global_side_effects():
    code = (
        "import sys, numpy as np, torch\n"
        "state = np.random.get_state()[1].copy(); t = torch.random.get_rng_state().clone()\n"
        "import pdts\n"
        "s = pdts.make_sampler('pdts', pdts.Box([0.0], [1.0]), batch_size=4, seed=0)\n"
        "s.update(s.sample(), [1.0, 2.0, 3.0, 4.0]); s.sample()\n"
        "assert (np.random.get_state()[1] == state).all(), 'global numpy RNG touched'\n"
        "assert torch.equal(torch.random.get_rng_state(), t), 'global torch RNG touched'\n"
        "heavy = [m for m in ('gymnasium', 'stable_baselines3', 'matplotlib', 'ray')\n"
        "         if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
