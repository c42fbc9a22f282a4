"""The dynamics test set shared by test_dynamics.py and test_compiled_dynamics.py.

Every supported joint kind, the bundled and example-robot-data arms, long random chains
and a random tree with armature and an unusual gravity.
"""

from __future__ import annotations

import functools
import importlib.metadata

import numpy as np
import pinocchio as pin

import vsc


def random_joint(rng: np.random.Generator, kind: int):
    """A joint of the supported kind number ``kind`` (0..7), unaligned ones on a random axis."""
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    return [pin.JointModelRevoluteUnaligned(axis), pin.JointModelPrismaticUnaligned(axis),
            pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ(),
            pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ()][kind]


def random_model(n: int, seed: int, tree: bool = False, extras: bool = False) -> pin.Model:
    """A random chain (or depth-first tree) with every supported joint kind among its first 8.

    Random placements, masses, centres of mass and rotated inertias; ``extras`` adds
    armature and a gravity of random direction.
    """
    rng = np.random.default_rng(seed)
    model = pin.Model()
    model.name = f"random_{'tree' if tree else 'chain'}_{n}"
    path = [0]
    for i in range(n):
        kind = i if i < 8 else int(rng.choice(8, p=[0.3, 0.1, 0.15, 0.15, 0.15, 0.05, 0.05, 0.05]))
        placement = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.uniform(-0.3, 0.3, 3))
        if tree:
            path = path[:int(rng.integers(1, len(path) + 1))]
        jid = model.addJoint(path[-1], random_joint(rng, kind), placement, f"j{i}")
        path.append(jid)
        rot = pin.exp3(rng.standard_normal(3))
        inertia = pin.Inertia(rng.uniform(0.2, 3.0), rng.uniform(-0.2, 0.2, 3),
                              rot @ np.diag(rng.uniform(0.005, 0.1, 3)) @ rot.T)
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    if extras:
        model.armature = rng.uniform(0.0, 0.5, n)
        model.gravity = pin.Motion(np.r_[rng.standard_normal(3) * 5.0, 0.0, 0.0, 0.0])
    return model


def _panda_with_fingers() -> pin.Model:
    """Panda as Pinocchio parses it: a tree, two prismatic fingers (PY, PrismaticUnaligned)."""
    robots = importlib.metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots")
    return pin.buildModelFromUrdf(str(robots / "panda_description/urdf/panda.urdf"))


MODEL_BUILDERS = {
    "two_link_planar": lambda: vsc.load_arm("two_link_planar").model,
    "panda": lambda: vsc.load_arm("panda").model,
    "panda_with_fingers": lambda: _panda_with_fingers(),
    "ur5": lambda: vsc.load_arm("ur5").model,
    "sample_manipulator": pin.buildSampleModelManipulator,
    "random_chain_12": lambda: random_model(12, seed=12),
    "random_chain_30": lambda: random_model(30, seed=30),
    "random_tree_12_extras": lambda: random_model(12, seed=7, tree=True, extras=True),
}
MODELS = list(MODEL_BUILDERS)


@functools.cache
def model_of(name: str) -> pin.Model:
    """The model of the test set called ``name`` (built once)."""
    return MODEL_BUILDERS[name]()


def random_state(model: pin.Model, seed: int, base: int) -> np.ndarray:
    """Rows q, dq, ddq, d3q, d4q ~ N(0, 1), from the generator seeded ``base + seed``."""
    return np.random.default_rng(base + seed).standard_normal((5, model.nv))


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """|a - b|_inf / max(1, |b|_inf)."""
    return float(np.max(np.abs(np.asarray(a) - b)) / max(1.0, np.max(np.abs(b))))
