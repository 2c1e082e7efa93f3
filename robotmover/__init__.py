"""robotmover: learning to move large objects from human demonstrations.

Host-side library (configuration, demonstrations, environment, USD export, CLI). The Warp
kernels live in :mod:`robotmover.kernels`, robot and object models in
:mod:`robotmover.scenes`, the trainer in :mod:`robotmover.train`.
"""

__version__ = "0.1.0"
