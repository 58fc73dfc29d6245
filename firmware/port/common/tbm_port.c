/* SPDX-License-Identifier: Apache-2.0 */
/*
 * The part of tbm_port.h that is the same on every port (linked with each of them): the names
 * of the port results and bus states, the argument checks of open, the bus state from an error
 * frame. What differs per port (opening, sending, receiving, time, the names of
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

/* The bits of linux/can/error.h that the state needs (the values are the kernel's ABI; spelt out so
 * that an MCU port, which has no such header, shares this function). */
#define ERR_CLASS_CRTL 0x00000004u      /* CAN_ERR_CRTL: controller problems, details in data[1] */
#define ERR_CLASS_BUSOFF 0x00000040u    /* CAN_ERR_BUSOFF */
#define ERR_CLASS_RESTARTED 0x00000100u /* CAN_ERR_RESTARTED: the controller restarted */
#define ERR_CRTL_RX_PASSIVE 0x10u       /* CAN_ERR_CRTL_RX_PASSIVE */
#define ERR_CRTL_TX_PASSIVE 0x20u       /* CAN_ERR_CRTL_TX_PASSIVE */
#define ERR_CRTL_ACTIVE 0x40u           /* CAN_ERR_CRTL_ACTIVE: back to error-active */

tbm_port_bus_state_t tbm_port_error_state(tbm_port_bus_state_t prev, uint32_t err_class, const uint8_t *data)
{
    const unsigned crtl = ((err_class & ERR_CLASS_CRTL) != 0u && data != NULL) ? (unsigned)data[1] : 0u;
    if ((err_class & ERR_CLASS_BUSOFF) != 0u) {
        return TBM_PORT_BUS_OFF;
    }
    if ((err_class & ERR_CLASS_RESTARTED) != 0u || (crtl & ERR_CRTL_ACTIVE) != 0u) {
        return TBM_PORT_BUS_ACTIVE;
    }
    if ((crtl & (ERR_CRTL_RX_PASSIVE | ERR_CRTL_TX_PASSIVE)) != 0u && prev != TBM_PORT_BUS_OFF) {
        return TBM_PORT_BUS_PASSIVE;
    }
    return prev;
}

const char *tbm_port_bus_state_str(tbm_port_bus_state_t st)
{
    switch (st) {
    case TBM_PORT_BUS_ACTIVE: return "error-active";
    case TBM_PORT_BUS_PASSIVE: return "error-passive";
    case TBM_PORT_BUS_OFF: return "bus-off";
    case TBM_PORT_BUS_STATE_COUNT_:
    default: return "unknown bus state";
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
