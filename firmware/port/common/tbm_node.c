/* SPDX-License-Identifier: Apache-2.0 */
/* An agent node on a CAN port: the loop body of the daemon and the bare-metal image. */
#include <string.h>

#include "tbm/tbm_node.h"

/* Bookkeeping after one node call that ran from t0_us to t1_us. */
static void after_call(tbm_bus_node_t *node, tbm_node_stats_t *stats, tbm_node_pass_t *pass, uint32_t t0_us,
                       uint32_t t1_us, uint32_t count)
{
    const tbm_bus_events_t *ev = tbm_bus_events(node);
    if (ev->sample_dropped) {
        stats->samples_dropped++;
        stats->compute_us = 0u;
        stats->compute_count = 0u;
        pass->samples_dropped++;
    }
    if (ev->solved > 0) {
        stats->compute_us += (uint32_t)(t1_us - t0_us); /* wraps correctly */
        stats->compute_count += count;
        pass->solves += ev->solved;
    }
    stats->outbox_dropped += (unsigned long)ev->tx_dropped;
    pass->outbox_dropped += ev->tx_dropped;
    stats->saturated += (unsigned long)ev->saturated;
    pass->saturated += ev->saturated;
    stats->config_faults += (unsigned long)ev->config_fault;
    pass->config_fault |= ev->config_fault;
    pass->sync_ignored |= ev->sync_ignored;
    if (ev->fault_rx) {
        stats->faults_received++;
        pass->faults_received++;
        pass->fault_source = ev->fault_source;
        pass->fault_trip = ev->fault_trip;
        pass->fault_code = ev->fault_code;
        pass->fault_detail = ev->fault_detail;
    }
    if (ev->stop_started != 0) {
        pass->stop_started = ev->stop_started;
    }
    if (ev->agent_silent != 0) {
        pass->agent_silent = ev->agent_silent;
    }
    pass->trip_reset |= ev->trip_reset;
    if (ev->drive_fault != 0) {
        pass->drive_fault = ev->drive_fault;
    }
    pass->samples_finished_late += ev->sample_finished_late;
    if (ev->sample_done) {
        tbm_bus_report_compute(node, stats->compute_us); /* goes out in the next sample's STATUS */
        tbm_bus_report_count(node, stats->compute_count);
        stats->last_compute_us = stats->compute_us;
        stats->last_compute_count = stats->compute_count;
        stats->compute_us = 0u;
        stats->compute_count = 0u;
        stats->samples_done++;
        pass->samples_done++;
    }
}

/* Send everything the node queued; a full transmit queue drops the frame (the port counts it).
 * A bus-off port sends nothing: the frames are discarded (they would go out stale after the
 * controller's restart). */
static tbm_node_result_t flush(tbm_port_t *port, tbm_bus_node_t *node, tbm_node_stats_t *stats,
                               tbm_node_pass_t *pass)
{
    tbm_can_frame_t f;
    if (tbm_port_bus_state(port) == TBM_PORT_BUS_OFF) {
        while (tbm_bus_pop(node, &f)) {
            pass->bus_off_discarded++;
            stats->bus_off_discarded++;
        }
        return TBM_NODE_OK;
    }
    while (tbm_bus_pop(node, &f)) {
        const tbm_port_status_t st = tbm_port_send(port, &f);
        if (st == TBM_PORT_TX_FULL) {
            pass->tx_full++;
            pass->tx_full_id = f.id;
        } else if (st != TBM_PORT_OK) {
            return TBM_NODE_PORT_SEND;
        }
    }
    return TBM_NODE_OK;
}

/* Follow the port's bus state: bus-off stops the node, the controller's restart resumes it. */
static void follow_bus_state(const tbm_port_t *port, tbm_bus_node_t *node, tbm_node_stats_t *stats,
                             tbm_node_pass_t *pass)
{
    const tbm_port_bus_state_t st = tbm_port_bus_state(port);
    pass->bus_state = st;
    if (st != stats->bus_state) {
        const int off = st == TBM_PORT_BUS_OFF;
        pass->bus_state_changed = 1;
        if (off) {
            stats->bus_offs++;
        }
        if (off || stats->bus_state == TBM_PORT_BUS_OFF) {
            tbm_bus_bus_off(node, off, tbm_port_time_us());
            if (tbm_bus_events(node)->stop_started != 0) {
                pass->stop_started = tbm_bus_events(node)->stop_started;
            }
        }
        stats->bus_state = st;
    }
}

static tbm_node_result_t library_error(tbm_node_pass_t *pass, const char *call, tbm_err_t err)
{
    pass->err = err;
    pass->failed_call = call;
    return TBM_NODE_LIBRARY;
}

tbm_port_status_t tbm_node_open(tbm_port_t *port, const tbm_bus_node_t *node, const char *ifname,
                                tbm_node_stats_t *stats)
{
    uint32_t ids[TBM_PORT_MAX_IDS];
    tbm_port_config_t cfg;
    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if (node == NULL || stats == NULL) {
        memset(port, 0, sizeof(*port));
        port->handle = -1;
        port->failed_op = TBM_PORT_OP_ARGS;
        return TBM_PORT_FAILURE;
    }
    memset(stats, 0, sizeof(*stats));
    cfg.ifname = ifname;
    cfg.kind = node->set.kind;
    cfg.rx_ids = ids;
    cfg.n_rx_ids = tbm_bus_rx_ids(node, ids, TBM_PORT_MAX_IDS);
    cfg.error_frames = 1;
    if (cfg.n_rx_ids > TBM_PORT_MAX_IDS) {
        memset(port, 0, sizeof(*port));
        port->handle = -1;
        port->failed_op = TBM_PORT_OP_ARGS;
        return TBM_PORT_FAILURE;
    }
    return tbm_port_open(port, &cfg);
}

tbm_node_result_t tbm_node_pass(tbm_port_t *port, tbm_bus_node_t *node, tbm_node_stats_t *stats,
                                uint32_t max_wait_us, tbm_node_pass_t *pass)
{
    tbm_can_frame_t f;
    tbm_node_result_t r;
    tbm_err_t err;
    uint32_t wait_us, t0_us, t1_us, c0, c1;

    if (pass == NULL) {
        return TBM_NODE_LIBRARY;
    }
    memset(pass, 0, sizeof(*pass));
    pass->failed_call = "";
    if (port == NULL || node == NULL || stats == NULL) {
        return library_error(pass, "tbm_node_pass", TBM_ERR_NULL);
    }
    wait_us = tbm_bus_next_deadline(node, tbm_port_time_us());
    if (wait_us > max_wait_us) {
        wait_us = max_wait_us;
    }
    pass->rx = tbm_port_recv(port, &f, wait_us);
    switch (pass->rx) {
    case TBM_PORT_FRAME:
        t0_us = tbm_port_time_us();
        c0 = tbm_port_instructions();
        err = tbm_bus_on_frame(node, &f, t0_us);
        c1 = tbm_port_instructions();
        t1_us = tbm_port_time_us();
        if (err != TBM_OK) {
            return library_error(pass, "tbm_bus_on_frame", err);
        }
        after_call(node, stats, pass, t0_us, t1_us, c1 - c0); /* wraps correctly */
        break;
    case TBM_PORT_ERROR_FRAME:
        tbm_bus_count_bus_error(node);
        pass->error_class = port->last_error_class;
        break;
    case TBM_PORT_TIMEOUT:
    case TBM_PORT_INTERRUPTED:
        break;
    case TBM_PORT_OK:
    case TBM_PORT_TX_FULL:
    case TBM_PORT_FAILURE:
    case TBM_PORT_STATUS_COUNT_:
    default:
        return TBM_NODE_PORT_RECV;
    }
    follow_bus_state(port, node, stats, pass);
    r = flush(port, node, stats, pass);
    if (r != TBM_NODE_OK) {
        return r;
    }
    t0_us = tbm_port_time_us();
    c0 = tbm_port_instructions();
    err = tbm_bus_poll(node, t0_us);
    c1 = tbm_port_instructions();
    t1_us = tbm_port_time_us();
    if (err != TBM_OK) {
        return library_error(pass, "tbm_bus_poll", err);
    }
    after_call(node, stats, pass, t0_us, t1_us, c1 - c0);
    return flush(port, node, stats, pass);
}

tbm_node_result_t tbm_node_fail(tbm_port_t *port, tbm_bus_node_t *node, uint16_t detail)
{
    tbm_node_pass_t pass;
    tbm_node_stats_t stats;
    if (port == NULL || node == NULL) {
        return TBM_NODE_LIBRARY;
    }
    memset(&pass, 0, sizeof(pass));
    memset(&stats, 0, sizeof(stats));
    tbm_bus_fail(node, detail);
    return flush(port, node, &stats, &pass);
}

const char *tbm_node_result_str(tbm_node_result_t r)
{
    switch (r) {
    case TBM_NODE_OK: return "ok";
    case TBM_NODE_LIBRARY: return "library call failed";
    case TBM_NODE_PORT_RECV: return "CAN receive failed";
    case TBM_NODE_PORT_SEND: return "CAN send failed";
    case TBM_NODE_RESULT_COUNT_:
    default: return "unknown result";
    }
}
