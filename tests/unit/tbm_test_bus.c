/* SPDX-License-Identifier: Apache-2.0 */
/* Bus-node helpers of the Unity tests (tbm_test_bus.h). */
#include "tbm_test_bus.h"

#include "unity.h"
#include "tbm/tbm_canopen.h"

void td_nmt_start(tbm_bus_node_t *n)
{
    tbm_can_frame_t f;
    while (tbm_bus_pop(n, &f)) {
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_nmt(TBM_CO_NMT_START, 0, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(n, &f, 0u));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_OPERATIONAL, n->nmt.state);
}
