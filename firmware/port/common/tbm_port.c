/* SPDX-License-Identifier: Apache-2.0 */
/*
 * The part of tbm_port.h that is the same on every port (linked with each of them): the names
 * of the port results. What differs per port (opening, sending, receiving, time, the names of
 * its steps and the hints for its error codes) is in firmware/port/<target>/.
 */
#include <string.h>

#include "tbm/tbm_port.h"

const char *tbm_port_status_str(tbm_port_status_t st)
{
    switch (st) {
    case TBM_PORT_OK: return "ok";
    case TBM_PORT_FRAME: return "frame";
    case TBM_PORT_TIMEOUT: return "timeout";
    case TBM_PORT_ERROR_FRAME: return "error frame";
    case TBM_PORT_INTERRUPTED: return "interrupted";
    case TBM_PORT_TX_FULL: return "transmit queue full";
    case TBM_PORT_FAILURE: return "failure";
    case TBM_PORT_STATUS_COUNT_:
    default: return "unknown result";
    }
}

tbm_port_status_t tbm_port_open_begin(tbm_port_t *port, const tbm_port_config_t *cfg, int args_error)
{
    size_t len;

    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    memset(port, 0, sizeof(*port));
    port->handle = -1;
    if (cfg == NULL || cfg->n_rx_ids < 0 || cfg->n_rx_ids > TBM_PORT_MAX_IDS ||
        (cfg->n_rx_ids > 0 && cfg->rx_ids == NULL) ||
        (cfg->kind != TBM_BUS_CLASSIC && cfg->kind != TBM_BUS_FD)) {
        port->failed_op = TBM_PORT_OP_ARGS;
        port->os_error = args_error;
        return TBM_PORT_FAILURE;
    }
    if (cfg->ifname != NULL) {
        len = strlen(cfg->ifname);
        if (len >= (size_t)TBM_PORT_IFNAME_MAX) {
            port->failed_op = TBM_PORT_OP_ARGS;
            port->os_error = args_error;
            return TBM_PORT_FAILURE;
        }
        memcpy(port->ifname, cfg->ifname, len + 1u);
    }
    return TBM_PORT_OK;
}
