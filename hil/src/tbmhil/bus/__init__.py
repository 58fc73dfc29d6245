# SPDX-License-Identifier: Apache-2.0
"""The CAN side: the protocol's frames (:mod:`.protocol`), the bus-load model (:mod:`.busload`),
CAN logs (:mod:`.canlog`), the agent processes (:mod:`.agents`), the harness that runs the loop
over SocketCAN (:mod:`.harness`) and the virtme-ng VM for kernels without SocketCAN (:mod:`.vm`)."""
