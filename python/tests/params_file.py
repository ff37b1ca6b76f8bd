"""A params file (``pm-sim identify``'s format) of the paper's model with a
chosen friction table, for the tests that hand the controller a model."""

from __future__ import annotations

PAPER_MODEL = """[geometry]
base_radius = 0.2
platform_radius = 0.339
stroke_min = 0.45
stroke_max = 1.05
gravity = [0.0, 0.0, -9.807]

[platform]
mass = 12.75
inertia = [[0.077, 0.0, 0.0], [0.0, 0.107, 0.0], [0.0, 0.0, 0.183]]

[lower]
mass = 0.95
com = 0.23
inertia = [[0.0288, 0.0, 0.0], [0.0, 0.0289, 0.0], [0.0, 0.0, 0.0005]]

[upper]
mass = 1.1
com = 0.22
inertia = [[0.0265, 0.0, 0.0], [0.0, 0.0267, 0.0], [0.0, 0.0, 0.0003]]
"""


def paper_params(viscous: float, coulomb: float, offsets: list[float]) -> str:
    """The paper's model with one friction row per limb (1–4): ``viscous``
    (N s/m), ``coulomb`` (N) and that limb's ``offsets`` entry (N)."""
    return PAPER_MODEL + "".join(
        f"\n[[friction]]\nviscous = {viscous}\ncoulomb = {coulomb}\noffset = {offset}\n"
        for offset in offsets
    )
