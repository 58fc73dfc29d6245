/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Linux port of tbm_port.h: SocketCAN raw socket (PF_CAN, SOCK_RAW, CAN_RAW), classic or CAN FD
 * (CAN_RAW_FD_FRAMES), kernel receive filters on exactly the node's identifiers
 * (CAN_RAW_FILTER), error frames (CAN_RAW_ERR_FILTER), poll() timeouts and CLOCK_MONOTONIC.
 *
 * The socket is non-blocking: tbm_port_recv() waits in poll(); tbm_port_send() retries a full
 * transmit queue (EAGAIN / ENOBUFS) for up to TBM_PORT_TX_WAIT_US. Nothing here prints: every
 * failure is reported to the caller through failed_op and os_error (errno).
 */
#define _DEFAULT_SOURCE 1 /* struct ifreq, SIOCGIFINDEX (net/if.h, sys/ioctl.h) under -std=c99 */

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include <net/if.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>

#include "tbm/tbm_port.h"

#ifndef AF_CAN
#error "this C library has no AF_CAN (SocketCAN); build the bare-metal port instead"
#endif

/* Fail: remember the step and errno, close what is open. */
static tbm_port_status_t fail(tbm_port_t *port, tbm_port_op_t op, int err)
{
    port->failed_op = op;
    port->os_error = err;
    return TBM_PORT_FAILURE;
}

static tbm_port_status_t fail_open(tbm_port_t *port, tbm_port_op_t op, int err)
{
    if (port->handle >= 0) {
        (void)close(port->handle);
    }
    port->handle = -1;
    port->flags = 0u;
    return fail(port, op, err);
}

tbm_port_status_t tbm_port_open(tbm_port_t *port, const tbm_port_config_t *cfg)
{
    struct can_filter filters[TBM_PORT_MAX_IDS];
    struct sockaddr_can addr;
    struct ifreq ifr;
    size_t name_len;
    int fd, on, i, fl;
    can_err_mask_t err_mask;

    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    memset(port, 0, sizeof(*port));
    port->handle = -1;
    if (cfg == NULL || cfg->ifname == NULL || cfg->n_rx_ids < 0 || cfg->n_rx_ids > TBM_PORT_MAX_IDS ||
        (cfg->n_rx_ids > 0 && cfg->rx_ids == NULL) ||
        (cfg->kind != TBM_BUS_CLASSIC && cfg->kind != TBM_BUS_FD)) {
        return fail(port, TBM_PORT_OP_ARGS, EINVAL);
    }
    name_len = strlen(cfg->ifname);
    if (name_len == 0u) {
        return fail(port, TBM_PORT_OP_ARGS, EINVAL);
    }
    if (name_len >= TBM_PORT_IFNAME_MAX || name_len >= sizeof(ifr.ifr_name)) {
        return fail(port, TBM_PORT_OP_ARGS, ENAMETOOLONG);
    }
    memcpy(port->ifname, cfg->ifname, name_len + 1u);
    for (i = 0; i < cfg->n_rx_ids; ++i) {
        if (cfg->rx_ids[i] > CAN_SFF_MASK) {
            return fail(port, TBM_PORT_OP_ARGS, EINVAL);
        }
    }

    fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        return fail_open(port, TBM_PORT_OP_SOCKET, errno);
    }
    port->handle = fd;

    memset(&ifr, 0, sizeof(ifr));
    memcpy(ifr.ifr_name, cfg->ifname, name_len + 1u);
    if (ioctl(fd, SIOCGIFINDEX, &ifr) < 0) {
        return fail_open(port, TBM_PORT_OP_IFINDEX, errno);
    }
    memset(&addr, 0, sizeof(addr));
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;

    /* The interface must be up (bind would succeed on a down one and every read fail later). */
    memset(&ifr, 0, sizeof(ifr));
    memcpy(ifr.ifr_name, cfg->ifname, name_len + 1u);
    if (ioctl(fd, SIOCGIFFLAGS, &ifr) < 0) {
        return fail_open(port, TBM_PORT_OP_IFSTATE, errno);
    }
    if ((ifr.ifr_flags & IFF_UP) == 0) {
        return fail_open(port, TBM_PORT_OP_IFSTATE, ENETDOWN);
    }

    if (cfg->kind == TBM_BUS_FD) {
        /* CAN FD needs an interface MTU of CANFD_MTU (72); a classic-only one has CAN_MTU (16). */
        memset(&ifr, 0, sizeof(ifr));
        memcpy(ifr.ifr_name, cfg->ifname, name_len + 1u);
        if (ioctl(fd, SIOCGIFMTU, &ifr) < 0) {
            return fail_open(port, TBM_PORT_OP_IFSTATE, errno);
        }
        if (ifr.ifr_mtu < (int)CANFD_MTU) {
            return fail_open(port, TBM_PORT_OP_IFSTATE, EPROTONOSUPPORT);
        }
        on = 1;
        if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof(on)) < 0) {
            return fail_open(port, TBM_PORT_OP_FD, errno);
        }
        port->flags |= TBM_PORT_F_FD;
    }

    /* Exactly the node's identifiers: standard data frames (no EFF, no RTR) with these ids. */
    for (i = 0; i < cfg->n_rx_ids; ++i) {
        filters[i].can_id = (canid_t)cfg->rx_ids[i];
        filters[i].can_mask = (canid_t)(CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG);
    }
    if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, cfg->n_rx_ids > 0 ? filters : NULL,
                   (socklen_t)((size_t)cfg->n_rx_ids * sizeof(filters[0]))) < 0) {
        return fail_open(port, TBM_PORT_OP_FILTER, errno);
    }

    if (cfg->error_frames) {
        err_mask = (can_err_mask_t)CAN_ERR_MASK;
        if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &err_mask, sizeof(err_mask)) < 0) {
            return fail_open(port, TBM_PORT_OP_ERR_FILTER, errno);
        }
        port->flags |= TBM_PORT_F_ERR_FRAMES;
    }

    fl = fcntl(fd, F_GETFL, 0);
    if (fl < 0 || fcntl(fd, F_SETFL, fl | O_NONBLOCK) < 0) {
        return fail_open(port, TBM_PORT_OP_SOCKET, errno);
    }
    if (bind(fd, (struct sockaddr *)&addr, sizeof(addr)) < 0) {
        return fail_open(port, TBM_PORT_OP_BIND, errno);
    }
    port->flags |= TBM_PORT_F_OPEN;
    return TBM_PORT_OK;
}

/* Milliseconds for poll(), rounded up so that a wait never ends before its deadline. */
static int poll_ms(uint32_t timeout_us)
{
    return (int)(timeout_us / 1000u + (timeout_us % 1000u != 0u ? 1u : 0u));
}

tbm_port_status_t tbm_port_send(tbm_port_t *port, const tbm_can_frame_t *f)
{
    struct canfd_frame cf;
    size_t size;
    uint32_t start = 0u;
    int waited = 0;

    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if ((port->flags & TBM_PORT_F_OPEN) == 0u) {
        return fail(port, TBM_PORT_OP_CLOSED, EBADF);
    }
    if (f == NULL || f->id > CAN_SFF_MASK || f->len > TBM_CAN_MAX_LEN || (f->fd == 0u && f->len > CAN_MAX_DLEN) ||
        (f->fd != 0u && (port->flags & TBM_PORT_F_FD) == 0u)) {
        return fail(port, TBM_PORT_OP_ARGS, EINVAL);
    }
    memset(&cf, 0, sizeof(cf));
    cf.can_id = (canid_t)f->id;
    cf.len = f->len;
    if (f->fd) {
        cf.flags = CANFD_BRS; /* data phase at the data bit rate, as the bus-load model assumes */
    }
    memcpy(cf.data, f->data, f->len);
    size = f->fd ? CANFD_MTU : CAN_MTU; /* struct can_frame is a prefix of struct canfd_frame */

    for (;;) {
        const ssize_t n = write(port->handle, &cf, size);
        int err;
        if (n == (ssize_t)size) {
            port->tx_frames++;
            return TBM_PORT_OK;
        }
        if (n >= 0) {
            return fail(port, TBM_PORT_OP_WRITE, EIO); /* a raw CAN socket writes whole frames */
        }
        err = errno;
        if (err == EINTR) {
            continue;
        }
        if (err != EAGAIN && err != EWOULDBLOCK && err != ENOBUFS) {
            return fail(port, TBM_PORT_OP_WRITE, err);
        }
        /* Transmit queue full: wait for room (ENOBUFS is the qdisc's verdict, which poll() does
         * not report, so wait in 1 ms steps) up to TBM_PORT_TX_WAIT_US. */
        if (!waited) {
            start = tbm_port_time_us();
            waited = 1;
        } else if ((uint32_t)(tbm_port_time_us() - start) >= TBM_PORT_TX_WAIT_US) {
            port->tx_dropped++;
            return TBM_PORT_TX_FULL;
        }
        {
            struct pollfd pfd;
            pfd.fd = port->handle;
            pfd.events = POLLOUT;
            pfd.revents = 0;
            if (err == ENOBUFS) {
                (void)poll(NULL, 0, 1);
            } else if (poll(&pfd, 1, 1) < 0 && errno != EINTR) {
                return fail(port, TBM_PORT_OP_POLL, errno);
            }
        }
    }
}

tbm_port_status_t tbm_port_recv(tbm_port_t *port, tbm_can_frame_t *f, uint32_t timeout_us)
{
    const uint32_t start = tbm_port_time_us();

    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if ((port->flags & TBM_PORT_F_OPEN) == 0u) {
        return fail(port, TBM_PORT_OP_CLOSED, EBADF);
    }
    if (f == NULL) {
        return fail(port, TBM_PORT_OP_ARGS, EINVAL);
    }
    for (;;) {
        struct pollfd pfd;
        struct canfd_frame cf;
        ssize_t n;
        int r;
        const uint32_t used = (uint32_t)(tbm_port_time_us() - start);
        const uint32_t left = used >= timeout_us ? 0u : timeout_us - used;

        pfd.fd = port->handle;
        pfd.events = POLLIN;
        pfd.revents = 0;
        r = poll(&pfd, 1, poll_ms(left));
        if (r < 0) {
            if (errno == EINTR) {
                return TBM_PORT_INTERRUPTED;
            }
            return fail(port, TBM_PORT_OP_POLL, errno);
        }
        if (r == 0) {
            return TBM_PORT_TIMEOUT;
        }
        if ((pfd.revents & POLLNVAL) != 0) {
            return fail(port, TBM_PORT_OP_POLL, EBADF);
        }
        /* POLLIN, or POLLERR / POLLHUP: read() returns the frame or the error (ENETDOWN, ...). */
        n = read(port->handle, &cf, sizeof(cf));
        if (n < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
                continue;
            }
            return fail(port, TBM_PORT_OP_READ, errno);
        }
        if ((n != (ssize_t)CAN_MTU && n != (ssize_t)CANFD_MTU) ||
            cf.len > (n == (ssize_t)CAN_MTU ? CAN_MAX_DLEN : CANFD_MAX_DLEN)) {
            port->rx_ignored++;
            continue;
        }
        if ((cf.can_id & CAN_ERR_FLAG) != 0u) {
            port->rx_error_frames++;
            port->last_error_class = (uint32_t)(cf.can_id & CAN_ERR_MASK);
            port->bus_state = tbm_port_error_state(port->bus_state, port->last_error_class, cf.data);
            memset(f, 0, sizeof(*f));
            f->id = port->last_error_class;
            f->len = CAN_ERR_DLC;
            memcpy(f->data, cf.data, CAN_ERR_DLC);
            return TBM_PORT_ERROR_FRAME;
        }
        if ((cf.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG)) != 0u) {
            port->rx_ignored++; /* the filters pass none of these; kept for safety */
            continue;
        }
        f->id = (uint32_t)(cf.can_id & CAN_SFF_MASK);
        f->len = cf.len;
        f->fd = (uint8_t)(n == (ssize_t)CANFD_MTU ? 1u : 0u);
        memset(f->data, 0, sizeof(f->data));
        memcpy(f->data, cf.data, cf.len);
        port->rx_frames++;
        return TBM_PORT_FRAME;
    }
}

tbm_port_bus_state_t tbm_port_bus_state(const tbm_port_t *port)
{
    /* the error frames (CAN_RAW_ERR_FILTER = CAN_ERR_MASK) carry every change the driver reports */
    if (port == NULL || (port->flags & TBM_PORT_F_OPEN) == 0u) {
        return TBM_PORT_BUS_ACTIVE;
    }
    return port->bus_state;
}

void tbm_port_close(tbm_port_t *port)
{
    if (port == NULL || (port->flags & TBM_PORT_F_OPEN) == 0u) {
        return;
    }
    (void)close(port->handle);
    port->handle = -1;
    port->flags = 0u;
}

uint32_t tbm_port_time_us(void)
{
    struct timespec ts;
    uint64_t us;
    if (clock_gettime(CLOCK_MONOTONIC, &ts) != 0) {
        return 0u; /* cannot fail with CLOCK_MONOTONIC on Linux */
    }
    us = (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
    return (uint32_t)us; /* wraps */
}

/* No instruction counter on Linux (perf counters need privileges and a PMU): no count on the bus. */
uint32_t tbm_port_instructions(void)
{
    return 0u;
}

const char *tbm_port_op_str(tbm_port_op_t op)
{
    switch (op) {
    case TBM_PORT_OP_NONE: return "no failure";
    case TBM_PORT_OP_ARGS: return "invalid arguments";
    case TBM_PORT_OP_SOCKET: return "socket(PF_CAN, SOCK_RAW, CAN_RAW)";
    case TBM_PORT_OP_IFINDEX: return "ioctl(SIOCGIFINDEX)";
    case TBM_PORT_OP_IFSTATE: return "interface state";
    case TBM_PORT_OP_FD: return "setsockopt(CAN_RAW_FD_FRAMES)";
    case TBM_PORT_OP_FILTER: return "setsockopt(CAN_RAW_FILTER)";
    case TBM_PORT_OP_ERR_FILTER: return "setsockopt(CAN_RAW_ERR_FILTER)";
    case TBM_PORT_OP_BIND: return "bind";
    case TBM_PORT_OP_POLL: return "poll";
    case TBM_PORT_OP_READ: return "read";
    case TBM_PORT_OP_WRITE: return "write";
    case TBM_PORT_OP_CLOSED: return "port not open";
    case TBM_PORT_OP_COUNT_:
    default: return "unknown step";
    }
}

const char *tbm_port_hint(const tbm_port_t *port)
{
    if (port == NULL || port->failed_op == TBM_PORT_OP_NONE) {
        return "";
    }
    switch (port->os_error) {
    case EAFNOSUPPORT:
        return "this kernel has no SocketCAN; see tools/vcan_up.sh and the VM "
               "fallback (.venv/bin/python -m tbmhil.vm -- CMD)";
    case EPROTONOSUPPORT:
        if (port->failed_op == TBM_PORT_OP_IFSTATE) {
            return "the interface is not CAN FD capable (MTU 16); tools/vcan_up.sh sets MTU 72, or drop --fd";
        }
        return "the kernel has no CAN_RAW protocol (modprobe can-raw)";
    case ENODEV:
        if (port->failed_op == TBM_PORT_OP_BIND) {
            return "not a CAN interface";
        }
        return "no such network interface; bring it up first (sudo tools/vcan_up.sh IFACE)";
    case ENETDOWN:
        return "the interface is down (sudo ip link set up IFACE, or tools/vcan_up.sh)";
    case ENOPROTOOPT:
        return "the kernel lacks this CAN_RAW socket option (CAN FD needs Linux >= 3.6)";
    case ENAMETOOLONG:
        return "interface names have at most 15 characters";
    case EPERM:
    case EACCES:
        return "not permitted";
    default:
        return "";
    }
}
