# SPDX-License-Identifier: Apache-2.0
"""Operator actions to ROV commands by the linear map u = G a, and the optimal-map solver."""
