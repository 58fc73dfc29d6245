/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_settings.h (the controller settings by name, driven by the generated table of
 * tbm_schema.c) and of the member table of tbm_abi.h.
 *
 * The expectations are written from the schema's documented semantics, not read back from the
 * table under test: a setting set by name changes exactly its own field (every other byte of the
 * struct is compared), the ranges below are the ones firmware/schema/tbm.toml documents, and the
 * defaults are the ones tbm_agent.h documents.
 */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"

void setUp(void) {}
void tearDown(void) {}

static tbm_agent_settings_t defaults(void)
{
    tbm_agent_settings_t s;
    memset(&s, 0, sizeof(s));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, 4, 2, TBM_MODE_SEQUENTIAL));
    return s;
}

static void test_find_folds_case_and_dashes(void)
{
    const int h = tbm_settings_find("horizon");
    TEST_ASSERT_TRUE(h >= 0 && h < TBM_SETTING_COUNT);
    TEST_ASSERT_EQUAL_STRING("horizon", tbm_schema_setting(h)->name);
    TEST_ASSERT_EQUAL_INT(h, tbm_settings_find("HORIZON"));
    TEST_ASSERT_EQUAL_INT(tbm_settings_find("conv_tol_Nm"), tbm_settings_find("conv-tol-nm"));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find("horizo"));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find("horizons"));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find(""));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find(NULL));
    TEST_ASSERT_NULL(tbm_schema_setting(-1));
    TEST_ASSERT_NULL(tbm_schema_setting(TBM_SETTING_COUNT));
    TEST_ASSERT_NULL(tbm_schema_setting_text(TBM_SETTING_COUNT));
}

/* The structure is not settable by name: it has its own options. */
static void test_structure_is_not_a_setting(void)
{
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find("mode"));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find("n_agents"));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find("agent_of_motor"));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_find("n_blocks")); /* block_len sets it */
}

/* Setting r_du by name writes s.r_du and nothing else (the horizon: also the default blocks). */
static void test_set_changes_only_its_field(void)
{
    const tbm_agent_settings_t before = defaults();
    tbm_agent_settings_t s = before, expect = before;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("r_du"), 3.5));
    expect.r_du = 3.5;
    TEST_ASSERT_EQUAL_MEMORY(&expect, &s, sizeof(s));

    s = before;
    expect = before;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("horizon"), 250.0));
    expect.horizon = 250; /* and the default blocks follow it (test_blocks_follow_horizon) */
    expect.n_blocks = tbm_settings_default_blocks(250, expect.block_len);
    TEST_ASSERT_EQUAL_MEMORY(&expect, &s, sizeof(s));

    s = before;
    expect = before;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("terminal_cost"), 1.0));
    expect.terminal_cost = 1;
    TEST_ASSERT_EQUAL_MEMORY(&expect, &s, sizeof(s));
}

static void test_set_list_sets_its_count(void)
{
    static const int blocks[] = {5, 10, 20};
    const tbm_agent_settings_t before = defaults();
    tbm_agent_settings_t s = before, expect = before;
    const int *got = NULL;
    const int i = tbm_settings_find("block_len");
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set_list(&s, i, blocks, 3));
    expect.n_blocks = 3;
    memcpy(expect.block_len, blocks, sizeof(blocks));
    TEST_ASSERT_EQUAL_MEMORY(&expect, &s, sizeof(s));
    TEST_ASSERT_EQUAL_INT(3, tbm_settings_get_list(&s, i, &got));
    TEST_ASSERT_EQUAL_INT_ARRAY(blocks, got, 3);
    /* a scalar setter refuses a list and vice versa */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_settings_set(&s, i, 3.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_settings_set_list(&s, tbm_settings_find("horizon"), blocks, 1));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_get_list(&s, tbm_settings_find("horizon"), &got));
}

/* Refused values leave s as it was and return the setting's own error code. */
static void test_refused_values(void)
{
    static const struct {
        const char *name;
        double value;
        tbm_err_t want;
    } cases[] = {
        {"Ts_s", 0.0005, TBM_ERR_SAMPLE_TIME},   {"Ts_s", 0.2, TBM_ERR_SAMPLE_TIME},
        {"horizon", 0.0, TBM_ERR_HORIZON},       {"horizon", 150.5, TBM_ERR_HORIZON},
        {"horizon", (double)TBM_MAX_HORIZON + 1.0, TBM_ERR_HORIZON},
        {"r_du", -1.0, TBM_ERR_WEIGHT},          {"q_track", INFINITY, TBM_ERR_WEIGHT},
        {"w_share", NAN, TBM_ERR_WEIGHT},        {"terminal_cost", 2.0, TBM_ERR_SETTING},
        {"terminal_cost", 0.5, TBM_ERR_SETTING}, {"correction_gain", 1.5, TBM_ERR_SETTING},
        {"qp_accuracy", 0.0, TBM_ERR_SETTING},   {"qp_accuracy", 1.0, TBM_ERR_SETTING},
        {"qp_iterations", -1.0, TBM_ERR_SETTING}, {"max_iterations", 0.0, TBM_ERR_SETTING},
        {"conv_tol_Nm", -0.1, TBM_ERR_SETTING},
    };
    static const int zero_block[] = {1, 0, 2};
    static int too_many[TBM_MAX_BLOCKS + 1];
    const tbm_agent_settings_t before = defaults();
    tbm_agent_settings_t s = before;
    size_t k;
    int i;
    for (k = 0; k < sizeof(cases) / sizeof(cases[0]); ++k) {
        TEST_ASSERT_EQUAL_INT_MESSAGE(cases[k].want, tbm_settings_set(&s, tbm_settings_find(cases[k].name), cases[k].value),
                                      cases[k].name);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(&before, &s, sizeof(s), cases[k].name);
    }
    i = tbm_settings_find("block_len");
    for (k = 0; k < sizeof(too_many) / sizeof(too_many[0]); ++k) {
        too_many[k] = 1;
    }
    TEST_ASSERT_EQUAL_INT(TBM_ERR_HORIZON, tbm_settings_set_list(&s, i, zero_block, 3));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_HORIZON, tbm_settings_set_list(&s, i, too_many, TBM_MAX_BLOCKS + 1));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_HORIZON, tbm_settings_set_list(&s, i, zero_block, 0));
    TEST_ASSERT_EQUAL_MEMORY(&before, &s, sizeof(s));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_settings_set(&s, -1, 1.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_settings_set(&s, TBM_SETTING_COUNT, 1.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_settings_set(NULL, 0, 1.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_settings_set_list(&s, i, NULL, 1));
}

/* The edges of the ranges are in (closed intervals) or out (open ones). */
static void test_range_edges(void)
{
    tbm_agent_settings_t s = defaults();
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("Ts_s"), 0.001));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("Ts_s"), 0.1));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("horizon"), (double)TBM_MAX_HORIZON));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("w_sync"), 0.0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("qp_accuracy"), 0.999));
    /* the agent takes any p_max; a bus node at most TBM_PROTO_MAX_ITERATIONS */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("max_iterations"), 200.0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_check(&s, NULL));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_settings_check_bus(&s, NULL));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, tbm_settings_find("max_iterations"), TBM_PROTO_MAX_ITERATIONS));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_check_bus(&s, NULL));
}

/* tbm_settings_check names the first offender; tbm_agent_settings_check returns its error. */
static void test_check_names_the_offender(void)
{
    tbm_agent_settings_t s = defaults();
    int bad = 7;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_check(&s, &bad));
    TEST_ASSERT_EQUAL_INT(-1, bad);
    s.w_share = -2.0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_WEIGHT, tbm_settings_check(&s, &bad));
    TEST_ASSERT_EQUAL_INT(tbm_settings_find("w_share"), bad);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_WEIGHT, tbm_agent_settings_check(&s, 4));
    s = defaults();
    s.n_blocks = 0;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_HORIZON, tbm_settings_check(&s, &bad));
    TEST_ASSERT_EQUAL_INT(tbm_settings_find("block_len"), bad);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_settings_check(NULL, &bad));
}

/* The defaults are those tbm_agent.h and the schema document, and reset restores them. */
static void test_defaults_and_reset(void)
{
    static const int blocks[] = {1, 2, 4, 8, 16, 32, 48, 64, 64, 61};
    tbm_agent_settings_t s = defaults(), r;
    double x = 0.0;
    TEST_ASSERT_EQUAL_DOUBLE(0.01, s.Ts_s);
    TEST_ASSERT_EQUAL_INT(300, s.horizon);
    TEST_ASSERT_EQUAL_INT(10, s.n_blocks);
    TEST_ASSERT_EQUAL_INT_ARRAY(blocks, s.block_len, 10);
    TEST_ASSERT_EQUAL_DOUBLE(10.0, s.r_du);
    TEST_ASSERT_EQUAL_DOUBLE(1e-4, s.qp_accuracy);
    TEST_ASSERT_EQUAL_INT(3, s.max_iterations);
    TEST_ASSERT_EQUAL_DOUBLE(0.1, s.conv_tol_Nm);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_get(&s, tbm_settings_find("qp_max_iterations"), &x));
    TEST_ASSERT_EQUAL_DOUBLE(1000.0, x);
    r = s;
    r.horizon = 7;
    r.r_du = 0.5;
    r.n_blocks = 1;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_reset(&r));
    TEST_ASSERT_EQUAL_MEMORY(&s, &r, sizeof(s)); /* the structure (mode, partition) untouched too */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_settings_reset(NULL));
    /* every default is within its own range */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_check(&s, NULL));
}

/*
 * The blocks follow the horizon (tbm_settings_default_blocks): the documented rule for several
 * horizons, the default itself at Hp = 300 and above; setting the horizon alone gives a layout
 * tbm_agent_settings_check accepts (Hp = 100 was refused before: the default blocks sum to 300),
 * in either order with block_len; blocks set by the caller stay.
 */
static void test_blocks_follow_horizon(void)
{
    static const int def[] = {1, 2, 4, 8, 16, 32, 48, 64, 64, 61};
    static const int h100[] = {1, 2, 4, 8, 16, 32, 37};
    static const int h50[] = {1, 2, 4, 8, 16, 19};
    static const int h70[] = {1, 2, 4, 8, 16, 39}; /* remainder 7 < 32 / 2: the last block lengthens */
    static const int mine[] = {5, 5, 5};
    int b[TBM_MAX_BLOCKS];
    const int ih = tbm_settings_find("horizon"), ib = tbm_settings_find("block_len");
    tbm_agent_settings_t s = defaults();
    int hp;
    TEST_ASSERT_EQUAL_INT(10, tbm_settings_default_blocks(300, b));
    TEST_ASSERT_EQUAL_INT_ARRAY(def, b, 10);
    TEST_ASSERT_EQUAL_INT(10, tbm_settings_default_blocks(1000, b));
    TEST_ASSERT_EQUAL_INT_ARRAY(def, b, 10);
    TEST_ASSERT_EQUAL_INT(7, tbm_settings_default_blocks(100, b));
    TEST_ASSERT_EQUAL_INT_ARRAY(h100, b, 7);
    TEST_ASSERT_EQUAL_INT(6, tbm_settings_default_blocks(50, b));
    TEST_ASSERT_EQUAL_INT_ARRAY(h50, b, 6);
    TEST_ASSERT_EQUAL_INT(6, tbm_settings_default_blocks(70, b));
    TEST_ASSERT_EQUAL_INT_ARRAY(h70, b, 6);
    TEST_ASSERT_EQUAL_INT(1, tbm_settings_default_blocks(1, b));
    TEST_ASSERT_EQUAL_INT(1, b[0]);
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_default_blocks(0, b));
    TEST_ASSERT_EQUAL_INT(-1, tbm_settings_default_blocks(10, NULL));
    /* every horizon: blocks >= 1 that sum to Hp (or the default, whose sum is 300, for Hp >= 300) */
    for (hp = 1; hp <= TBM_MAX_HORIZON; ++hp) {
        const int n = tbm_settings_default_blocks(hp, b);
        int i, sum = 0;
        TEST_ASSERT_TRUE(n >= 1 && n <= 10);
        for (i = 0; i < n; ++i) {
            TEST_ASSERT_TRUE(b[i] >= 1);
            sum += b[i];
        }
        TEST_ASSERT_EQUAL_INT(hp < 300 ? hp : 300, sum);
    }
    /* the horizon alone */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, ih, 100.0));
    TEST_ASSERT_EQUAL_INT(7, s.n_blocks);
    TEST_ASSERT_EQUAL_INT_ARRAY(h100, s.block_len, 7);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_check(&s, 4));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, ih, 1000.0));
    TEST_ASSERT_EQUAL_INT(10, s.n_blocks);
    TEST_ASSERT_EQUAL_INT_ARRAY(def, s.block_len, 10);
    /* blocks set by the caller stay, before or after the horizon */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set_list(&s, ib, mine, 3));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, ih, 100.0));
    TEST_ASSERT_EQUAL_INT(3, s.n_blocks);
    TEST_ASSERT_EQUAL_INT_ARRAY(mine, s.block_len, 3);
    s = defaults();
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set(&s, ih, 100.0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_settings_set_list(&s, ib, mine, 3));
    TEST_ASSERT_EQUAL_INT_ARRAY(mine, s.block_len, 3);
    /* a refused horizon changes nothing */
    s = defaults();
    TEST_ASSERT_EQUAL_INT(TBM_ERR_HORIZON, tbm_settings_set(&s, ih, 0.0));
    TEST_ASSERT_EQUAL_INT(10, s.n_blocks);
}

/* Every setting of the table has a name, a help line and a range that holds its default. */
static void test_table_is_complete(void)
{
    int i;
    for (i = 0; i < TBM_SETTING_COUNT; ++i) {
        const tbm_setting_t *d = tbm_schema_setting(i);
        TEST_ASSERT_NOT_NULL(d);
        TEST_ASSERT_TRUE(d->name[0] != '\0' && tbm_schema_setting_text(i)->help[0] != '\0');
        TEST_ASSERT_TRUE(d->min <= d->max && d->bus_max <= d->max);
        TEST_ASSERT_TRUE(d->offset < sizeof(tbm_agent_settings_t));
        TEST_ASSERT_EQUAL_INT_MESSAGE(i, tbm_settings_find(d->name), d->name);
        if (d->type == TBM_SETTING_LIST) {
            TEST_ASSERT_EQUAL_INT(TBM_MAX_BLOCKS, d->max_count);
            TEST_ASSERT_TRUE(d->def_count >= 1 && d->def_count <= d->max_count);
        }
    }
}

/* The member table of tbm_abi.h: names, offsets and sizes that fit their struct, in order. */
static void test_abi_member_table(void)
{
    int which, total = 0;
    for (which = 0; which < (int)TBM_ABI_STRUCT_COUNT_; ++which) {
        const size_t size = tbm_abi_sizeof((tbm_abi_struct_t)which);
        const int n = tbm_abi_field_count((tbm_abi_struct_t)which);
        size_t end = 0u;
        int i;
        TEST_ASSERT_TRUE(size > 0u);
        for (i = 0; i < n; ++i) {
            const char *name = NULL;
            size_t off = 0u, sz = 0u;
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_abi_field((tbm_abi_struct_t)which, i, &name, &off, &sz));
            TEST_ASSERT_NOT_NULL(name);
            TEST_ASSERT_TRUE(off >= end && sz > 0u && off + sz <= size); /* declaration order, no overlap */
            end = off + sz;
        }
        total += n;
    }
    TEST_ASSERT_TRUE(total > 100);
    {
        const char *name = NULL;
        size_t off = 0u, sz = 0u;
        /* a known member: the horizon of the settings */
        int i, found = 0;
        for (i = 0; i < tbm_abi_field_count(TBM_ABI_AGENT_SETTINGS); ++i) {
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_abi_field(TBM_ABI_AGENT_SETTINGS, i, &name, &off, &sz));
            if (strcmp(name, "horizon") == 0) {
                TEST_ASSERT_EQUAL_UINT(offsetof(tbm_agent_settings_t, horizon), off);
                TEST_ASSERT_EQUAL_UINT(sizeof(int), sz);
                found = 1;
            }
        }
        TEST_ASSERT_TRUE(found);
        TEST_ASSERT_EQUAL_INT(0, tbm_abi_field_count(TBM_ABI_BUS_NODE)); /* opaque */
        TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_abi_field(TBM_ABI_PARAMS, -1, &name, &off, &sz));
        TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_abi_field(TBM_ABI_STRUCT_COUNT_, 0, &name, &off, &sz));
        TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_abi_field(TBM_ABI_PARAMS, 0, NULL, &off, &sz));
    }
}

/* The message tables: one message per value, the documented fallback out of range. */
static void test_messages(void)
{
    TEST_ASSERT_EQUAL_STRING("accepted", tbm_rx_class_str(TBM_RX_OK));
    TEST_ASSERT_EQUAL_STRING("unknown receive verdict", tbm_rx_class_str(TBM_RX_CLASS_COUNT_));
    TEST_ASSERT_EQUAL_STRING("no fault", tbm_fault_str(TBM_FAULT_NONE));
    TEST_ASSERT_EQUAL_STRING("unknown fault", tbm_fault_str(TBM_FAULT_CODE_COUNT_));
    TEST_ASSERT_EQUAL_STRING("unknown status", tbm_qp_status_str(TBM_QP_STATUS_COUNT_));
    TEST_ASSERT_TRUE(strcmp(tbm_qp_status_str(TBM_QP_CERTIFIED), tbm_qp_status_str(TBM_QP_NONFINITE)) != 0);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_find_folds_case_and_dashes);
    RUN_TEST(test_structure_is_not_a_setting);
    RUN_TEST(test_set_changes_only_its_field);
    RUN_TEST(test_set_list_sets_its_count);
    RUN_TEST(test_refused_values);
    RUN_TEST(test_range_edges);
    RUN_TEST(test_check_names_the_offender);
    RUN_TEST(test_defaults_and_reset);
    RUN_TEST(test_blocks_follow_horizon);
    RUN_TEST(test_table_is_complete);
    RUN_TEST(test_abi_member_table);
    RUN_TEST(test_messages);
    return UNITY_END();
}
