# SPDX-License-Identifier: Apache-2.0
"""The ROV camera as a BlueROV2 streams it: H.264 in RTP over UDP, sent and received."""
