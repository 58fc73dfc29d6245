/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_node.h
 * @brief An agent node on a CAN port: the loop body that the Linux daemon (firmware/app/tbm-agent.c)
 *        and the bare-metal image (firmware/cross/main.c) share.
 *
 * tbm_bus.h is the node's state machine and never touches a port or a clock; tbm_port.h is the
 * port. This module joins them: it opens the port with the node's receive identifiers, and one
 * pass (tbm_node_pass) waits for a frame until the node's next deadline, feeds it to the node
 * (an error frame is counted as a bus error), sends what the node queued, polls the node's
 * timeouts, sends again, and measures the compute time of the calls that solved; when a sample
 * ends, that time is reported to the node (tbm_bus_report_compute: it goes out in the next
 * STATUS), and so is the port's instruction count of the same calls (tbm_port_instructions,
 * tbm_bus_report_count: STATUS page 5, sent every sample by a port that counts).
 *
 * Bus-off: after the receive, a pass reads the port's bus state (tbm_port_bus_state). Bus-off
 * stops the node (tbm_bus_bus_off: FAULT BUS_ERROR and the safe stop of its setpoints); while the
 * port stays bus-off, everything the node queues is discarded, not sent (the controller cannot
 * send, and the frames would go out stale after the restart); when the controller is back
 * (restarted: Linux restart-ms, docs/safety.md), the node sends FAULT BUS_ERROR (detail
 * TBM_BUS_FAULT_BUS_OFF) and resumes at the first valid SYNC, bumplessly. The node never restarts
 * the controller itself.
 *
 * The caller owns the loop, so it decides when to stop (a signal, a reset) and what to
 * tell its user about the pass (tbm_node_pass_t). Like tbm_port.h it is linked with a port and
 * is not part of libtbm; it never prints and never allocates.
 *
 *     tbm_node_open(&port, &node, "can0", &stats);
 *     for (;;) {
 *         if (tbm_node_pass(&port, &node, &stats, max_wait_us, &pass) != TBM_NODE_OK) break;
 *         ... report pass.samples_done, pass.outbox_dropped, pass.saturated, pass.tx_full ...
 *     }
 *     tbm_port_close(&port);
 */
#ifndef TBM_NODE_H
#define TBM_NODE_H

#include <stdint.h>
#include "tbm/tbm_bus.h"
#include "tbm/tbm_port.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Result of a pass. */
typedef enum {
    TBM_NODE_OK = 0,       /**< the pass ran (whatever it received); see tbm_node_pass_t */
    TBM_NODE_LIBRARY,      /**< a node call failed: tbm_node_pass_t.err and .failed_call */
    TBM_NODE_PORT_RECV,    /**< receiving failed: the port's failed_op and os_error */
    TBM_NODE_PORT_SEND,    /**< sending failed (not a full queue, which drops and goes on) */
    TBM_NODE_RESULT_COUNT_ /**< number of results (not a result) */
} tbm_node_result_t;

/** Totals since tbm_node_open (caller-owned; tbm_node_open clears them). */
typedef struct {
    uint32_t compute_us;            /**< compute time of the sample in progress so far, us */
    uint32_t last_compute_us;       /**< compute time of the last sample that ended, us */
    uint32_t compute_count;         /**< tbm_port_instructions() of the sample in progress so far */
    uint32_t last_compute_count;    /**< tbm_port_instructions() of the last sample that ended (0: the port does not count) */
    unsigned long samples_done;     /**< samples that ended with setpoints sent */
    unsigned long samples_dropped;  /**< samples dropped (measurement timeout, trip) */
    unsigned long outbox_dropped;   /**< frames that did not fit in the node's outbox (never sent) */
    unsigned long saturated;        /**< values sent clamped to their DBC range */
    unsigned long config_faults;    /**< CONFIG frames with another configuration hash (node off) */
    unsigned long faults_received;  /**< FAULT and TRIP frames of the other nodes */
    unsigned long bus_offs;         /**< times the port went bus-off */
    unsigned long bus_off_discarded; /**< frames the node queued while bus-off, discarded (never sent) */
    tbm_port_bus_state_t bus_state; /**< the port's bus state at the last pass (tbm_port_bus_state) */
} tbm_node_stats_t;

/** What one pass did (cleared by every pass). */
typedef struct {
    tbm_port_status_t rx;        /**< what the receive returned (TBM_PORT_FRAME, _TIMEOUT, ...) */
    uint32_t error_class;        /**< rx == TBM_PORT_ERROR_FRAME: the port's last_error_class */
    int solves;                  /**< QP solves run in this pass (tbm_bus_events_t.solved of its calls) */
    int samples_done;            /**< samples that ended in this pass (setpoints queued) */
    int samples_dropped;         /**< samples dropped in this pass */
    int outbox_dropped;          /**< frames the node's outbox could not hold in this pass */
    int saturated;               /**< values queued clamped in this pass */
    int config_fault;            /**< 1: a CONFIG with another configuration hash arrived (node off) */
    int sync_ignored;            /**< 1: a SYNC was ignored, the configuration is not confirmed */
    int faults_received;         /**< FAULT / TRIP frames of other nodes in this pass; the last one: */
    int fault_source;            /**< its source (agent id 0-based, TBM_PROTO_SUPERVISOR) */
    int fault_trip;              /**< 1: a TRIP */
    int fault_code;              /**< its tbm_fault_t */
    int fault_detail;            /**< its detail */
    int stop_started;            /**< tbm_bus_stop_t begun in this pass (0: none) */
    int agent_silent;            /**< agent declared silent in this pass + 1 (0: none) */
    int trip_reset;              /**< 1: a RESET cleared the latched trip */
    int drive_fault;             /**< motor (0-based) + 1 of an own CiA 402 drive whose fault began in this
                                      pass (FAULT DRIVE sent; tbm_bus_events_t.drive_fault); 0: none */
    int samples_finished_late;   /**< samples a SYNC ended (late sequences substituted) */
    int bus_state_changed;       /**< 1: the port's bus state changed in this pass (to bus_state) */
    tbm_port_bus_state_t bus_state; /**< the port's bus state after the receive */
    int bus_off_discarded;       /**< frames discarded in this pass because the port is bus-off */
    int tx_full;                 /**< frames the port dropped on a full transmit queue in this pass */
    uint32_t tx_full_id;         /**< identifier of the last of them */
    tbm_err_t err;               /**< TBM_NODE_LIBRARY: the library's error code */
    const char *failed_call;     /**< TBM_NODE_LIBRARY: "tbm_bus_on_frame" or "tbm_bus_poll"; else "" */
} tbm_node_pass_t;

/**
 * Open the port on interface ifname for node (initialised by tbm_bus_init): its bus kind, receive
 * filters on exactly tbm_bus_rx_ids(), error frames on; clear *stats. Returns what tbm_port_open
 * returns, or TBM_PORT_FAILURE with failed_op TBM_PORT_OP_ARGS if an argument is NULL or the node
 * needs more than TBM_PORT_MAX_IDS identifiers.
 */
tbm_port_status_t tbm_node_open(tbm_port_t *port, const tbm_bus_node_t *node, const char *ifname,
                                tbm_node_stats_t *stats);

/**
 * One pass of the node loop (see the file comment); waits for a frame at most
 * min(the node's next deadline, max_wait_us) (UINT32_MAX: until the deadline). Fills *pass and
 * updates *stats; returns TBM_NODE_OK or the failure that ended the pass (a NULL argument:
 * TBM_NODE_LIBRARY with TBM_ERR_NULL in pass->err when pass itself is not NULL). A failure ends
 * the pass where it happens: what the node queued stays queued and its timeouts are not polled,
 * so the caller must not just go on (the daemon exits, the bare-metal image stops the node).
 * One line per pass is enough to report it: a pass ends at most one sample and drops at most one.
 */
tbm_node_result_t tbm_node_pass(tbm_port_t *port, tbm_bus_node_t *node, tbm_node_stats_t *stats,
                                uint32_t max_wait_us, tbm_node_pass_t *pass);

/** The node stops on an error: queue FAULT NODE_ERROR (detail, e.g. the tbm_err_t) and send what
 *  the node queued (tbm_bus_fail). Returns TBM_NODE_OK or TBM_NODE_PORT_SEND (the bus is gone). */
tbm_node_result_t tbm_node_fail(tbm_port_t *port, tbm_bus_node_t *node, uint16_t detail);

/** Name of a pass result, e.g. "CAN receive failed"; never NULL. */
const char *tbm_node_result_str(tbm_node_result_t r);

#ifdef __cplusplus
}
#endif

#endif /* TBM_NODE_H */
