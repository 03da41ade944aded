# SPDX-License-Identifier: Apache-2.0
"""The operator console: what the pilot sees, in a browser."""
