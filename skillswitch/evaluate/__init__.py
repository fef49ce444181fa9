"""Evaluation: gait classification, rollout metrics, figures and video."""
