"""Thin trainer on rsl-rl-lib PPO: train / play / eval."""
