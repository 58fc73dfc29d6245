# SPDX-License-Identifier: Apache-2.0
"""What a run leaves behind: the trace, its summary, CSV and rerun recording (:mod:`.trace`), the live
rerun view during the run (:mod:`.live`) and plots (:mod:`.plots`)."""
