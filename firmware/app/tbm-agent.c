/* SPDX-License-Identifier: Apache-2.0 */
/*
 * tbm-agent: one MPC agent node of the distributed drive controller on a CAN bus.
 *
 *   tbm-agent --id I --motors 1,2 --bus vcan0 [--fd] [--config FILE] [options]
 *   tbm-agent --machine FILE --id I --bus vcan0 [options]
 *
 * Builds one agent (tbm_agent_init with the machine file's parameters and settings, --machine FILE,
 * or tbm_params_default and tbm_agent_settings_default, then the config file and the command line
 * override), one bus node (tbm_bus_init), opens the CAN
 * interface through the port (tbm_port.h, SocketCAN on Linux) with the node's receive
 * identifiers, and runs the node loop of tbm_node.h (the one the bare-metal image runs) until
 * SIGINT or SIGTERM, telling the user what each pass did.
 *
 * Agent ids and motors are 1-based here (agent 1 owns motors 1,2 by default), 0-based in the
 * library. `--help` lists the options, the config file format and the exit codes; docs/agent.md
 * describes the daemon.
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "tbm/tbm.h"
#include "tbm/tbm_bus.h"
#include "tbm/tbm_node.h"
#include "tbm/tbm_port.h"

/* Options, config file and controller settings (the library's settings table). */
#include "tbm-agent/tbm_agentd_config.h"

/* Longest wait for a frame while the node waits for SYNC only (bounds the reaction to a signal
 * that arrives just before poll()). */
#define IDLE_WAIT_US 100000u

/* Everything the node needs, caller-owned (no heap). */
static tbm_agent_t g_agent;
static tbm_agent_cache_mem_t g_cache;
static tbm_agent_info_t g_info;
static tbm_agent_build_t g_scratch;
static tbm_bus_node_t g_node;
static tbm_port_t g_port;

static volatile sig_atomic_t g_stop;

/* ---- build --------------------------------------------------------------------------------- */

/* The agent (the resolved parameters and settings) and its bus node. Returns 0 or an exit code
 * (message printed). */
static int build(const tbm_agentd_config_t *c)
{
    tbm_err_t err = tbm_agent_init(&g_agent, &g_cache, (int)c->id - 1, &c->params, &c->settings, &g_scratch);
    if (err != TBM_OK) {
        tbm_agentd_msg("cannot build agent %ld: %s", c->id, tbm_err_str(err));
        return tbm_agentd_config_error(err) ? TBM_AGENTD_EXIT_CONFIG : TBM_AGENTD_EXIT_LIBRARY;
    }
    err = tbm_agent_info(&g_agent, &g_info);
    if (err == TBM_OK) {
        err = tbm_bus_init(&g_node, &g_agent, &c->bus_settings);
    }
    if (err == TBM_ERR_SIZE) {
        tbm_agentd_msg("cannot build the bus node of agent %ld: an agent's torque sequence needs more than %d SEQ frames "
            "on %s CAN (use --fd, or fewer motors or blocks per agent)", c->id, TBM_PROTO_SEQ_MAX_CHUNKS,
            c->bus_settings.kind == TBM_BUS_FD ? "FD" : "classic");
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (err != TBM_OK) {
        tbm_agentd_msg("cannot build the bus node of agent %ld: %s", c->id, tbm_err_str(err));
        return tbm_agentd_config_error(err) ? TBM_AGENTD_EXIT_CONFIG : TBM_AGENTD_EXIT_LIBRARY;
    }
    {
        /* the trip rule's rated torque T_N of each own motor (the machine file's T_N_Nm) */
        int i;
        for (i = 0; i < g_info.n_own; ++i) {
            const int m = g_info.own_motor[i];
            err = tbm_bus_set_rated(&g_node, m, (tbm_real_t)c->T_N_Nm[m]);
            if (err != TBM_OK) {
                tbm_agentd_msg("motor %d: T_N_Nm = %g N m: %s (T_N must be finite, at least T_max = %g N m and, "
                    "with native drives, below the MEAS torque range's end)", m + 1,
                    c->T_N_Nm[m], tbm_err_str(err), c->params.motor[m].T_max_Nm);
                return TBM_AGENTD_EXIT_CONFIG;
            }
        }
    }
    return 0;
}

/* ---- run ----------------------------------------------------------------------------------- */

static void on_signal(int sig)
{
    g_stop = sig;
}

static int install_signals(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof(sa));
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = 0; /* no SA_RESTART: poll() returns EINTR */
    if (sigaction(SIGINT, &sa, NULL) != 0 || sigaction(SIGTERM, &sa, NULL) != 0) {
        tbm_agentd_msg("cannot install the signal handlers: %s", strerror(errno));
        return TBM_AGENTD_EXIT_SYSTEM;
    }
    return 0;
}

/* Ready file: our pid, written atomically (temporary file + rename). */
static int write_ready_file(const char *path)
{
    char tmp[TBM_AGENTD_MAX_STR * 4 + 40];
    FILE *f;
    snprintf(tmp, sizeof(tmp), "%s.tmp.%ld", path, (long)getpid());
    f = fopen(tmp, "w");
    if (f == NULL) {
        tbm_agentd_msg("cannot write the ready file '%s': %s", tmp, strerror(errno));
        return TBM_AGENTD_EXIT_SYSTEM;
    }
    fprintf(f, "%ld\n", (long)getpid());
    if (fclose(f) != 0) {
        tbm_agentd_msg("cannot write the ready file '%s': %s", tmp, strerror(errno));
        (void)remove(tmp);
        return TBM_AGENTD_EXIT_SYSTEM;
    }
    if (rename(tmp, path) != 0) {
        tbm_agentd_msg("cannot create the ready file '%s': %s", path, strerror(errno));
        (void)remove(tmp);
        return TBM_AGENTD_EXIT_SYSTEM;
    }
    return 0;
}

static void port_error(const char *what)
{
    const char *hint = tbm_port_hint(&g_port);
    tbm_agentd_msg("%s %s: %s: %s%s%s", what, g_port.ifname[0] ? g_port.ifname : "(none)", tbm_port_op_str(g_port.failed_op),
        g_port.os_error ? strerror(g_port.os_error) : "failed", hint[0] ? ": " : "", hint);
}

/* 1 if the count went from total - added to total past a power of two (1, 2, 4, 8, ...): a pass
 * can add several at once, so testing total alone could stay silent forever. */
static int passed_power_of_two(unsigned long total, unsigned long added)
{
    const unsigned long before = total - added;
    return added > 0u && (total ^ before) > before;
}

/* What a pass of the node loop did, told to the user. */
static void report_pass(const tbm_agentd_config_t *o, const tbm_node_pass_t *pass, const tbm_node_stats_t *st)
{
    int i;
    if (pass->rx == TBM_PORT_ERROR_FRAME && o->verbose) {
        tbm_agentd_msg("agent %ld: CAN error frame on %s (class 0x%08lX)", o->id, o->bus, (unsigned long)pass->error_class);
    }
    if (pass->bus_state_changed) {
        /* every change of the controller's state: bus-off stops the node, the restart resumes it */
        tbm_agentd_msg("agent %ld: CAN controller of %s %s%s", o->id, o->bus, tbm_port_bus_state_str(pass->bus_state),
            pass->bus_state == TBM_PORT_BUS_OFF
                ? ": safe stop, nothing sent until the controller restarts (ip link set DEV type can restart-ms MS)"
                : (pass->stop_started == 0 && tbm_bus_stop_state(&g_node) == TBM_BUS_STOP_BUS_OFF
                       ? ": back on the bus, FAULT BUS_ERROR sent, resuming at the next SYNC" : ""));
    }
    if (pass->config_fault) {
        tbm_agentd_msg("agent %ld: the supervisor's CONFIG carries another configuration hash than this agent's "
            "0x%08lX (drive parameters, settings, protocol %d): staying off the bus until they match",
            o->id, (unsigned long)g_node.config_hash, TBM_PROTO_VERSION);
    }
    if (pass->sync_ignored && o->verbose && tbm_bus_config_state(&g_node) == TBM_BUS_CONFIG_UNKNOWN) {
        tbm_agentd_msg("agent %ld: SYNC ignored: no CONFIG from the supervisor yet", o->id);
    }
    if (pass->faults_received > 0) {
        /* every FAULT of another node is logged: the bus is never silent, neither is the log */
        const int sup = pass->fault_source == (int)TBM_PROTO_SUPERVISOR;
        char who[32];
        if (sup) {
            snprintf(who, sizeof(who), "the supervisor");
        } else {
            snprintf(who, sizeof(who), "agent %d", pass->fault_source + 1);
        }
        tbm_agentd_msg("agent %ld: %s from %s: %s (detail %d)%s", o->id, pass->fault_trip ? "TRIP" : "FAULT", who,
            tbm_fault_str((tbm_fault_t)pass->fault_code), pass->fault_detail,
            pass->faults_received > 1 ? " and more in this pass" : "");
    }
    if (pass->stop_started == (int)TBM_BUS_STOP_SYNC_LOSS) {
        tbm_agentd_msg("agent %ld: no SYNC for %lu periods of %.15g ms: safe stop, setpoints ramp to 0 in %.15g ms", o->id,
            (unsigned long)g_node.set.sync_watchdog, (double)g_node.set.sync_period_us / 1000.0,
            (double)g_node.set.stop_time_us / 1000.0);
    } else if (pass->stop_started == (int)TBM_BUS_STOP_TRIP) {
        tbm_agentd_msg("agent %ld: trip latched (%s): setpoints ramp to 0 until a RESET", o->id,
            tbm_fault_str((tbm_fault_t)g_node.trip_code));
    }
    if (pass->trip_reset) {
        tbm_agentd_msg("agent %ld: trip reset by the supervisor: restarting at the next SYNC", o->id);
    }
    if (pass->drive_fault > 0) {
        tbm_agentd_msg("agent %ld: the CiA 402 drive of motor %d faulted: FAULT DRIVE sent, fault resets follow", o->id,
            pass->drive_fault);
    }
    if (pass->agent_silent > 0) {
        tbm_agentd_msg("agent %ld: agent %d sent no sequence for %d samples: going on without it", o->id,
            pass->agent_silent, TBM_BUS_SILENT_SAMPLES);
    }
    if (pass->samples_dropped > 0 && o->verbose) {
        tbm_agentd_msg("agent %ld: sample %u dropped", o->id, (unsigned)g_node.sample);
    }
    if (pass->outbox_dropped > 0) {
        tbm_agentd_msg("agent %ld: sample %u: %d frame(s) did not fit in the node's outbox and were not sent", o->id,
            (unsigned)g_node.sample, pass->outbox_dropped);
    }
    /* Every clamped value once verbose, otherwise at the powers of two (a persistent cause is not
     * allowed to flood the log). */
    if (pass->saturated > 0 && (o->verbose || passed_power_of_two(st->saturated, (unsigned long)pass->saturated))) {
        tbm_agentd_msg("agent %ld: sample %u: %d value(s) outside their DBC range sent clamped (%lu so far)", o->id,
            (unsigned)g_node.sample, pass->saturated, st->saturated);
    }
    if (pass->tx_full > 0 && (o->verbose || passed_power_of_two(g_port.tx_dropped, (unsigned long)pass->tx_full))) {
        tbm_agentd_msg("agent %ld: CAN transmit queue of %s full: %d frame(s) dropped, the last 0x%03X (%lu so far)", o->id,
            o->bus, pass->tx_full, (unsigned)pass->tx_full_id, (unsigned long)g_port.tx_dropped);
    }
    if (pass->samples_done > 0 && o->verbose) {
        char line[TBM_AGENTD_MAX_STR * 4];
        size_t used;
        used = (size_t)snprintf(line, sizeof(line), "agent %ld: sample %u: %u iteration(s), %s, compute %lu us, T =",
                                o->id, (unsigned)g_node.sample, (unsigned)g_node.status.iterations_used,
                                g_node.status.converged == 1u ? "converged" : "not converged",
                                (unsigned long)st->last_compute_us);
        for (i = 0; i < g_info.n_own && used < sizeof(line); ++i) {
            used += (size_t)snprintf(line + used, sizeof(line) - used, " %.1f", (double)g_node.last_setpoint_Nm[i]);
        }
        tbm_agentd_msg("%s N m", line);
    }
}

static int run(const tbm_agentd_config_t *o)
{
    uint32_t unused;
    tbm_node_stats_t stats;
    int n_ids, rc = 0;

    /* tbm_node_open checks this too; here it gets a message with the numbers */
    n_ids = tbm_bus_rx_ids(&g_node, &unused, 0);
    if (n_ids > TBM_PORT_MAX_IDS) {
        tbm_agentd_msg("agent %ld needs %d receive identifiers, the port filters at most %d", o->id, n_ids, TBM_PORT_MAX_IDS);
        return TBM_AGENTD_EXIT_CONFIG;
    }
    if (tbm_node_open(&g_port, &g_node, o->bus, &stats) != TBM_PORT_OK) {
        port_error("cannot open CAN interface");
        return TBM_AGENTD_EXIT_CAN_OPEN;
    }
    if (o->ready_file[0] != '\0') {
        rc = write_ready_file(o->ready_file);
        if (rc != 0) {
            tbm_port_close(&g_port);
            return rc;
        }
    }
    if (o->verbose) {
        tbm_agentd_msg("agent %d of %d (%s, %s CAN) on %s: %d receive identifiers, ready", g_info.id + 1,
            g_agent.settings.n_agents, tbm_mode_str(g_agent.settings.mode),
            g_node.set.kind == TBM_BUS_FD ? "FD" : "classic", o->bus, n_ids);
    }

    /* IDLE_WAIT_US bounds every wait, so that a stop request is seen even without traffic. */
    while (!g_stop) {
        tbm_node_pass_t pass;
        const tbm_node_result_t r = tbm_node_pass(&g_port, &g_node, &stats, IDLE_WAIT_US, &pass);
        report_pass(o, &pass, &stats);
        if (r == TBM_NODE_LIBRARY) {
            tbm_agentd_msg("agent %ld: %s failed at sample %u: %s", o->id, pass.failed_call, (unsigned)g_node.sample,
                tbm_err_str(pass.err));
            rc = TBM_AGENTD_EXIT_LIBRARY;
            /* tell the bus before leaving it: FAULT NODE_ERROR, detail the library's error */
            if (tbm_node_fail(&g_port, &g_node, (uint16_t)pass.err) != TBM_NODE_OK) {
                tbm_agentd_msg("agent %ld: could not send FAULT NODE_ERROR", o->id);
            }
            break;
        }
        if (r != TBM_NODE_OK) {
            port_error(r == TBM_NODE_PORT_SEND ? "CAN send failed on" : "CAN receive failed on");
            rc = TBM_AGENTD_EXIT_CAN_IO;
            /* the port failed: try once (detail 0x100 + the port's failed operation) */
            if (tbm_node_fail(&g_port, &g_node, (uint16_t)(0x100u + (unsigned)g_port.failed_op)) != TBM_NODE_OK) {
                tbm_agentd_msg("agent %ld: could not send FAULT NODE_ERROR", o->id);
            }
            break;
        }
    }

    if (o->verbose) {
        tbm_agentd_msg("agent %ld: %s; %lu samples done, %lu dropped; frames: %lu received, %lu sent, %lu dropped, %lu error "
            "frames; %lu values sent clamped",
            o->id, g_stop ? (g_stop == SIGTERM ? "SIGTERM" : "SIGINT") : "stopping", stats.samples_done,
            stats.samples_dropped, (unsigned long)g_port.rx_frames, (unsigned long)g_port.tx_frames,
            (unsigned long)g_port.tx_dropped, (unsigned long)g_port.rx_error_frames, stats.saturated);
    }
    tbm_port_close(&g_port);
    if (o->ready_file[0] != '\0') {
        (void)remove(o->ready_file);
    }
    return rc;
}

int main(int argc, char **argv)
{
    static tbm_agentd_config_t cfg;
    int i, rc;

    for (i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            tbm_agentd_config_usage(stdout);
            return TBM_AGENTD_EXIT_CLEAN;
        }
        if (strcmp(argv[i], "--version") == 0) {
            tbm_agentd_config_version(stdout);
            return TBM_AGENTD_EXIT_CLEAN;
        }
    }
    rc = tbm_agentd_config_parse(argc, argv, &cfg);
    if (rc == 0) {
        rc = build(&cfg);
    }
    if (rc != 0) {
        return rc;
    }
    cfg.bus_settings = g_node.set; /* resolved: derived timeouts and the SYNC period */
    if (cfg.print_config) {
        uint32_t ids[TBM_PORT_MAX_IDS];
        int k = tbm_bus_rx_ids(&g_node, ids, TBM_PORT_MAX_IDS);
        tbm_agentd_config_print(stdout, &cfg, &g_info, ids, k < TBM_PORT_MAX_IDS ? k : TBM_PORT_MAX_IDS);
        return TBM_AGENTD_EXIT_CLEAN;
    }
    rc = install_signals();
    if (rc != 0) {
        return rc;
    }
    return run(&cfg);
}
