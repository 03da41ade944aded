# SPDX-License-Identifier: Apache-2.0
"""Hand landmarks, head pose and the hand-gesture classifier from camera images of the operator."""
