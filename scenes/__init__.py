"""Scene data: the kitchen task configuration (YAML) and the IIT-AFF label tables.

Nothing here holds logic; `sim/` reads these files and builds the MuJoCo model from them.
"""

from pathlib import Path

SCENES_DIR = Path(__file__).resolve().parent
DEFAULT_TASK_CONFIG = SCENES_DIR / "kitchen_pour.yaml"
