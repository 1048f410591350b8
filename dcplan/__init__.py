"""dcplan: learned collision checking (DeepCollide, Fastron FK) for OMPL motion planning.

Importing dcplan starts no PyBullet client, meshcat server or torch thread pool; those come with the
modules that need them.
"""

from .dataset import Dataset, sample_uniform, uniform_samples
from .errors import ConfigurationError, DatasetError, DcplanError, SceneError
from .generator import generate
from .groundtruth import GroundTruth, label
from .kinematics import Kinematics
from .scene import Scene, list_scenes, load_scene, save_scene

__all__ = [
    "ConfigurationError",
    "Dataset",
    "DatasetError",
    "DcplanError",
    "GroundTruth",
    "Kinematics",
    "Scene",
    "SceneError",
    "generate",
    "label",
    "list_scenes",
    "load_scene",
    "sample_uniform",
    "save_scene",
    "uniform_samples",
]
__version__ = "0.1.0"
