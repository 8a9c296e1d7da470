"""IIT-AFF label conventions, exactly as in the public dataset (Nguyen et al. 2017) and AffordanceNet.

Object and affordance ids are shared by the simulator's ground truth, the synthetic dataset and the network, so
that models and data stay compatible with the real IIT-AFF data.
"""

OBJECT_CLASSES: tuple[str, ...] = (
    "background",
    "bowl",
    "tvm",
    "pan",
    "hammer",
    "knife",
    "cup",
    "drill",
    "racket",
    "spatula",
    "bottle",
)
OBJECT_ID: dict[str, int] = {name: i for i, name in enumerate(OBJECT_CLASSES)}

AFFORDANCES: tuple[str, ...] = (
    "background",
    "contain",
    "cut",
    "display",
    "engine",
    "grasp",
    "hit",
    "pound",
    "support",
    "w-grasp",
)
AFFORDANCE_ID: dict[str, int] = {name: i for i, name in enumerate(AFFORDANCES)}

NUM_OBJECT_CLASSES = len(OBJECT_CLASSES)  # 11 including background
NUM_AFFORDANCES = len(AFFORDANCES)  # 10 including background

# RGB colours of the original AffordanceNet demo, indexed by affordance id.
AFFORDANCE_COLORS: tuple[tuple[int, int, int], ...] = (
    (250, 222, 200),  # background
    (205, 0, 0),  # contain
    (34, 139, 34),  # cut
    (128, 192, 192),  # display
    (42, 42, 165),  # engine
    (128, 64, 128),  # grasp
    (0, 102, 204),  # hit
    (11, 134, 184),  # pound
    (153, 153, 0),  # support
    (141, 134, 0),  # w-grasp
)

# Where two objects' affordances overlap in the image-level map, the higher priority wins; contain is lowest.
# The merging is this project's: the original demo shows each object's mask on its own and merges nothing, but
# an image-level map is what the oracle records and what F_beta^w scores. Ordered from lowest to highest.
AFFORDANCE_PRIORITY: tuple[int, ...] = (0, 1, 8, 3, 4, 6, 7, 2, 9, 5)
