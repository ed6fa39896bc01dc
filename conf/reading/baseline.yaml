# @package _global_
# Reading "baseline": the project's defaults, unchanged (docs/fidelity.md). Selecting it changes nothing;
# it exists so that a sweep over readings can name the baseline: -m reading=baseline,reward-replace
readings:
  baseline: true
