# SPDX-License-Identifier: Apache-2.0
"""Training and evaluation of the hand-gesture classifier (torch); see docs/gesture.md."""
