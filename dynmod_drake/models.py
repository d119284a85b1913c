"""Model files shipped with the package and plant construction helpers."""
from pathlib import Path

from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
ARM3_SDF = MODELS_DIR / "arm3.sdf"
UR10_URDF = MODELS_DIR / "ur10.urdf"


def resolve_model_path(path):
    """Return an existing model path: absolute, relative to the working
    directory, or relative to the repository's models/ folder."""
    p = Path(path)
    for candidate in (p, Path.cwd() / p, MODELS_DIR / p, MODELS_DIR.parent / p):
        if candidate.is_file():
            return candidate.resolve()
    raise FileNotFoundError(f"model file not found: {path!r} (looked in ., {MODELS_DIR})")


def load_plant(model_file, *, time_step=0.0, builder=None):
    """Parse ``model_file`` into a MultibodyPlant (continuous by default),
    finalize it and return it. If ``builder`` is given, the plant is added
    to it (without a SceneGraph)."""
    plant = MultibodyPlant(time_step)
    if builder is not None:
        builder.AddSystem(plant)
    Parser(plant).AddModels(str(resolve_model_path(model_file)))
    plant.Finalize()
    return plant
