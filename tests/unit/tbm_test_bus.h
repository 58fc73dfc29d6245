/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Bus-node helpers shared by the Unity tests that drive a tbm_bus_node_t (test_bus.c,
 * test_bus_faults.c, test_cia402.c, test_node.c, test_safety.c). Test code only: it asserts
 * with Unity. Linked into every test program (the Makefile's shared test code).
 */
#ifndef TBM_TEST_BUS_H
#define TBM_TEST_BUS_H

#include "tbm/tbm_bus.h"

/*
 * Bring node n to NMT operational as the supervisor does under the CANopen plan: drop what it
 * queued so far (its boot-up), then hand it an NMT "start remote node" to all nodes (node-ID 0)
 * at time 0 us, and assert it is operational (a pre-operational node takes no PDO).
 */
void td_nmt_start(tbm_bus_node_t *n);

#endif /* TBM_TEST_BUS_H */
