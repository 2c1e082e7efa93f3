"""Human-object demonstrations: data model, synthetic generator, OMOMO loader, chains, storage.

The pipeline, host side and pure numpy::

    demos (synthetic | OMOMO | .npz)  ->  ReferenceBank (20 Hz, float32)  ->  uploaded once to the GPU

Typical use::

    from robotmover.demos import default_reference_bank, generate_demos, build_reference_bank

    bank = default_reference_bank("chair")            # cached synthetic set, no download
    demos = generate_demos("stick", 10, seed=3)       # or load_omomo([...]) / load_demos(path)
    bank = build_reference_bank(demos)

See ``docs/demos.md`` for the conventions, the data model and the file format.
"""

from robotmover.demos.data import (
    ARM_KEYPOINTS,
    CATEGORIES,
    KEYPOINT_INDEX,
    KEYPOINTS,
    Demonstration,
    DemoValidationError,
    heading_from_lateral,
    heading_from_shoulders,
)
from robotmover.geometry import (
    angular_velocity,
    chain_dirs_from_nodes,
    object_plane_frame,
    quat_slerp,
    to_object_plane,
    yaw_from_quat,
)
from robotmover.demos.omomo import (
    OMOMO_OBJECT_CATEGORIES,
    OmomoContactConfig,
    OmomoImportReport,
    load_omomo,
    omomo_forward_kinematics,
    omomo_object_name,
)
from robotmover.demos.processing import (
    ARM_BOTH,
    ARM_LEFT,
    ARM_RIGHT,
    CHAIN_NODES,
    CONTROL_DT,
    IG_KEYPOINTS,
    ProcessedClip,
    ReferenceBank,
    TWO_ARM_STYLES,
    aggregate_chains,
    classify_two_arm,
    build_reference_bank,
    dominant_arm,
    process_demo,
    resample_demo,
)
from robotmover.demos.storage import (
    FORMAT_VERSION,
    NAMED_SETS,
    DemoFile,
    DemoFileError,
    default_demo_file,
    default_reference_bank,
    demo_file_of,
    load_demos,
    load_reference_bank,
    named_reference_bank,
    named_set,
    save_demos,
)
from robotmover.demos.synthetic import MOTION_MODES, MotionConfig, generate_demo, generate_demos

__all__ = [
    "ARM_BOTH",
    "ARM_KEYPOINTS",
    "ARM_LEFT",
    "ARM_RIGHT",
    "CATEGORIES",
    "CHAIN_NODES",
    "CONTROL_DT",
    "DemoFile",
    "DemoFileError",
    "DemoValidationError",
    "Demonstration",
    "FORMAT_VERSION",
    "IG_KEYPOINTS",
    "KEYPOINTS",
    "KEYPOINT_INDEX",
    "MOTION_MODES",
    "MotionConfig",
    "OMOMO_OBJECT_CATEGORIES",
    "OmomoContactConfig",
    "OmomoImportReport",
    "ProcessedClip",
    "NAMED_SETS",
    "named_set",
    "demo_file_of",
    "ReferenceBank",
    "TWO_ARM_STYLES",
    "aggregate_chains",
    "classify_two_arm",
    "angular_velocity",
    "build_reference_bank",
    "chain_dirs_from_nodes",
    "default_demo_file",
    "default_reference_bank",
    "dominant_arm",
    "generate_demo",
    "generate_demos",
    "heading_from_lateral",
    "heading_from_shoulders",
    "load_demos",
    "load_omomo",
    "load_reference_bank",
    "named_reference_bank",
    "object_plane_frame",
    "omomo_forward_kinematics",
    "omomo_object_name",
    "process_demo",
    "quat_slerp",
    "resample_demo",
    "save_demos",
    "to_object_plane",
    "yaw_from_quat",
]
