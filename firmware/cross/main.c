/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Bare-metal image: one drive-controller node, an agent of the machine the image was generated for
 * (tbm/tbm_machine.h: the caches that tools/gen_cache.py writes from a machine file, `make cross
 * CROSS_MACHINE=...`), running the node loop of tbm_node.h (the one the Linux daemon
 * firmware/app/tbm-agent.c runs) against the bare-metal port (firmware/port/baremetal): it attaches
 * its agent to the generated cache (no model build, no eigenvalues, no double precision on the MCU),
 * builds the bus node, opens the port with the node's receive identifiers and then runs passes:
 * wait for frames until the node's next deadline, feed them to the node, poll its timeouts, send
 * what it queued. So the image links and sizes exactly the protocol + bus + agent code a drive
 * controller runs. The stub port delivers no frames, so the node idles waiting for CONFIG and
 * SYNC; a board port delivers them: the PIL images (build/cross/<target>/pil.elf) link the port
 * of the emulated MPS2 boards (firmware/port/mps2: SLCAN over the UART, docs/hil.md).
 */
#include "tbm/tbm.h"
#include "tbm/tbm_bus.h"
#include "tbm/tbm_machine.h"
#include "tbm/tbm_node.h"
#include "tbm/tbm_port.h"

/* Which agent of the machine this node is (0-based). volatile: read at boot, so that a flash tool
 * (or the PIL harness, in a copy of the image) can set it without a rebuild. */
const volatile uint32_t tbm_image_agent_index = 0u;
/* The node's measurement and step timeouts, us; 0: tbm_bus_settings_default() (derived from the SYNC
 * period). Set like the agent index (the PIL harness: 0 unless --meas-timeout-ms / --step-timeout-ms,
 * with its lockstep SYNC period and the port's lockstep clock, firmware/port/mps2). */
const volatile uint32_t tbm_image_meas_timeout_us = 0u;
const volatile uint32_t tbm_image_step_timeout_us = 0u;
/* The node's SYNC period, us (its watchdog and the derived timeouts, tbm_bus.h); 0: Ts. */
const volatile uint32_t tbm_image_sync_period_us = 0u;

static tbm_agent_t agent;
static tbm_bus_node_t node;
static tbm_port_t port;
static tbm_node_stats_t stats;

/* Observable results, so that nothing is optimised away (and a debugger can watch them). */
volatile tbm_err_t tbm_image_status;
volatile tbm_port_status_t tbm_image_port_status;
volatile tbm_node_result_t tbm_image_node_result;
volatile uint32_t tbm_image_compute_us;
volatile uint32_t tbm_image_compute_count;
volatile unsigned long tbm_image_samples;

int main(void)
{
    tbm_bus_settings_t bus;
    const uint32_t index = tbm_image_agent_index;
    tbm_err_t err = TBM_ERR_PARTITION;

    if (index < (uint32_t)tbm_machine.n_agents) {
        err = tbm_agent_attach_mem(&agent, &tbm_machine.caches[index]);
    }
    if (err == TBM_OK) {
        tbm_bus_settings_default(&bus);
        bus.kind = tbm_machine.bus_kind;
        if (tbm_image_meas_timeout_us != 0u) {
            bus.meas_timeout_us = tbm_image_meas_timeout_us;
        }
        if (tbm_image_step_timeout_us != 0u) {
            bus.step_timeout_us = tbm_image_step_timeout_us;
        }
        bus.sync_period_us = tbm_image_sync_period_us;
        err = tbm_bus_init(&node, &agent, &bus);
    }
    tbm_image_status = err;
    if (err != TBM_OK) {
        for (;;) {
            /* Configuration error: a board would signal it and stay off the bus. */
        }
    }
    tbm_image_port_status = tbm_node_open(&port, &node, "can0", &stats);
    if (tbm_image_port_status != TBM_PORT_OK) {
        for (;;) {
            /* No CAN controller, or more identifiers than the filter bank holds: stay off the bus. */
        }
    }

    for (;;) {
        tbm_node_pass_t pass;
        const tbm_node_result_t r = tbm_node_pass(&port, &node, &stats, UINT32_MAX, &pass);
        tbm_image_compute_us = stats.last_compute_us;
        tbm_image_compute_count = stats.last_compute_count;
        tbm_image_samples = stats.samples_done;
        if (r != TBM_NODE_OK) {
            /* The failure stays visible (the port's failed_op / os_error say which step); the node
             * stops, off the bus: a board would report it and reset. */
            tbm_image_node_result = r;
            if (r == TBM_NODE_LIBRARY) {
                tbm_image_status = pass.err;
            } else {
                tbm_image_port_status = TBM_PORT_FAILURE;
            }
            tbm_port_close(&port);
            for (;;) {
            }
        }
    }
}
