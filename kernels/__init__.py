"""NVIDIA Warp kernels: contact detection, Interaction Chains, rewards, observations."""
