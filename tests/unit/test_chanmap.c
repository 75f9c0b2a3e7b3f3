/* The channel map (ingest/chanmap.h): identity entries for our names, the
 * configuration syntax of an entry with every way it can be wrong, lookups
 * by length-delimited name through the hash table at any size, the
 * listing, and chanmap_format's text read back as the same entry. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "tests/unit/ingest_fixtures.h"

static void test_identity(void **state)
{
    (void)state;
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    assert_int_equal(chanmap_n_ours(m), FX_N_OURS);
    assert_int_equal(chanmap_count(m), FX_N_OURS);
    for (int i = 0; i < FX_N_OURS; i++) {
        /* looked up by a length into a longer text: no NUL needed */
        char text[80];
        snprintf(text, sizeof text, "%s=1.5", fx_ours[i]);
        const chanmap_entry_t *e = chanmap_find(m, text, strlen(fx_ours[i]));
        assert_non_null(e);
        assert_int_equal(e->ch, i);
        assert_string_equal(e->rig, fx_ours[i]);
        assert_true(e->scale == 1 && e->offset == 0);
        assert_true(e->min == -INFINITY && e->max == INFINITY);
        assert_false(e->configured);
        assert_int_equal(e->id, i);
        assert_ptr_equal(chanmap_get(m, i), e);
        assert_string_equal(chanmap_our_name(m, i), fx_ours[i]);
        assert_int_equal(chanmap_our_index(m, fx_ours[i]), i);
    }
    /* prefixes, extensions and case are other names */
    assert_null(chanmap_find(m, "shaft_in_torque", 15));
    assert_null(chanmap_find(m, "shaft_in_torque_Nm2", 19));
    assert_null(chanmap_find(m, "SHAFT_IN_TORQUE_NM", 18));
    assert_null(chanmap_find(m, "", 0));
    assert_null(chanmap_get(m, -1));
    assert_null(chanmap_get(m, FX_N_OURS));
    assert_null(chanmap_our_name(m, FX_N_OURS));
    assert_int_equal(chanmap_our_index(m, "drive_speed_rpm"), -1);
    chanmap_destroy(m);
    chanmap_destroy(NULL);
}

static void test_create_refuses(void **state)
{
    (void)state;
    char why[256];
    const char *dup[] = {"a_Nm", "b_Nm", "a_Nm"};
    assert_null(chanmap_create(dup, 3, why, sizeof why));
    assert_string_equal(why, "ours[2]: 'a_Nm' given twice (first at ours[0])");
    const char *blank[] = {"a Nm"};
    assert_null(chanmap_create(blank, 1, why, sizeof why));
    assert_non_null(strstr(why, "ours[0]: a channel name is 1 to 63 bytes"));
    const char *empty[] = {"ok", ""};
    assert_null(chanmap_create(empty, 2, why, sizeof why));
    assert_non_null(strstr(why, "ours[1]:"));
    const char *none[] = {NULL};
    assert_null(chanmap_create(none, 1, why, sizeof why));
    char longname[65];
    memset(longname, 'x', 64);
    longname[64] = '\0';
    const char *toolong[] = {longname};
    assert_null(chanmap_create(toolong, 1, why, sizeof why));
    longname[63] = '\0'; /* 63 bytes: the most */
    chanmap_t *m = chanmap_create(toolong, 1, why, sizeof why);
    assert_non_null(m);
    chanmap_destroy(m);
    const char *ctl[] = {"a\tb"};
    assert_null(chanmap_create(ctl, 1, why, sizeof why));
    const char *bad_utf8[] = {"a\xC3"};
    assert_null(chanmap_create(bad_utf8, 1, why, sizeof why));
    assert_null(chanmap_create(fx_ours, 0, why, sizeof why));
    assert_string_equal(why, "ours: expected 1 to 1024 channel names, got 0");
    assert_null(chanmap_create(fx_ours, CHANMAP_OURS_MAX + 1, why, sizeof why));
}

static void test_add_entries(void **state)
{
    (void)state;
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    assert_int_equal(chanmap_add(m, "T1",
                                 "shaft_in_torque_Nm scale=1000 offset=-2.5 min=-5000 "
                                 "max=5000",
                                 why, sizeof why),
                     0);
    const chanmap_entry_t *e = chanmap_find(m, "T1", 2);
    assert_non_null(e);
    assert_int_equal(e->ch, FX_SHAFT_IN);
    assert_true(e->scale == 1000 && e->offset == -2.5 && e->min == -5000 && e->max == 5000);
    assert_true(e->configured);
    assert_int_equal(e->id, FX_N_OURS);
    /* blanks and tabs between options, any order, each optional */
    assert_int_equal(chanmap_add(m, "w", "  motor_speed_rpm\tmax=3000   scale=9.5492965855137211 ",
                                 why, sizeof why),
                     0);
    e = chanmap_find(m, "w", 1);
    assert_true(e->scale == 9.5492965855137211 && e->offset == 0 && e->min == -INFINITY &&
                e->max == 3000);
    /* a name with blanks inside, as a CSV header or an escaped line-protocol key has it */
    assert_int_equal(
        chanmap_add(m, "Load cell 2 [kN]", "load_torque_Nm scale=1e3", why, sizeof why), 0);
    assert_int_equal(chanmap_find(m, "Load cell 2 [kN]", 16)->ch, FX_LOAD_TORQUE);
    /* ignore */
    assert_int_equal(chanmap_add(m, "rig_status", "ignore", why, sizeof why), 0);
    assert_int_equal(chanmap_find(m, "rig_status", 10)->ch, CHANMAP_IGNORE);
    /* several rig names onto one channel of ours */
    assert_int_equal(chanmap_add(m, "T1_backup", "shaft_in_torque_Nm scale=1000", why, sizeof why),
                     0);
    /* replacing the identity entry of our own name keeps its place */
    int before = chanmap_count(m);
    assert_int_equal(chanmap_add(m, "housing_torque_Nm", "housing_torque_Nm min=-5000 max=5000",
                                 why, sizeof why),
                     0);
    assert_int_equal(chanmap_count(m), before);
    e = chanmap_get(m, FX_HOUSING_TORQUE);
    assert_string_equal(e->rig, "housing_torque_Nm");
    assert_true(e->configured && e->min == -5000 && e->max == 5000);
    assert_ptr_equal(chanmap_find(m, "housing_torque_Nm", 17), e);
    /* our name fed by another rig channel: the rig's motor_torque_Nm is our load torque */
    assert_int_equal(chanmap_add(m, "motor_torque_Nm", "load_torque_Nm", why, sizeof why), 0);
    assert_int_equal(chanmap_find(m, "motor_torque_Nm", 15)->ch, FX_LOAD_TORQUE);
    /* the listing: identities in our order, then the rest as added */
    static const char *const rest[] = {"T1", "w", "Load cell 2 [kN]", "rig_status", "T1_backup"};
    assert_int_equal(chanmap_count(m), FX_N_OURS + 5);
    for (int i = 0; i < 5; i++) {
        assert_string_equal(chanmap_get(m, FX_N_OURS + i)->rig, rest[i]);
        assert_int_equal(chanmap_get(m, FX_N_OURS + i)->id, FX_N_OURS + i);
    }
    chanmap_destroy(m);
}

static void test_add_refuses(void **state)
{
    (void)state;
    char why[512];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    static const char *const cases[][3] = {
        {"T1", "",
         "channel.T1: expected <our channel> [scale=] [offset=] [min=] [max=] or ignore, got "
         "nothing"},
        {"T1", "   ", "got nothing"},
        {"T1", "shaft_torque",
         "channel.T1: unknown channel 'shaft_torque' (ours: motor_speed_rpm, tool_speed_rpm,"},
        {"T1", "shaft_in_torque_Nm scale=abc",
         "channel.T1: scale: expected a decimal number, got 'abc'"},
        {"T1", "shaft_in_torque_Nm scale=", "channel.T1: scale: expected a decimal number, got ''"},
        {"T1", "shaft_in_torque_Nm scale=0x10", "scale: expected a decimal number, got '0x10'"},
        {"T1", "shaft_in_torque_Nm scale=inf", "scale: expected a decimal number, got 'inf'"},
        {"T1", "shaft_in_torque_Nm offset=nan", "offset: expected a decimal number, got 'nan'"},
        {"T1", "shaft_in_torque_Nm max=1e999", "max: expected a decimal number, got '1e999'"},
        {"T1", "shaft_in_torque_Nm min=1,5", "min: expected a decimal number, got '1,5'"},
        {"T1", "shaft_in_torque_Nm scale=0", "channel.T1: scale: must not be 0"},
        {"T1", "shaft_in_torque_Nm scale=-0.0", "scale: must not be 0"},
        {"T1", "shaft_in_torque_Nm min=5 max=5", "channel.T1: min (5) must be below max (5)"},
        {"T1", "shaft_in_torque_Nm min=6 max=5", "min (6) must be below max (5)"},
        {"T1", "shaft_in_torque_Nm max=1e39",
         "channel.T1: max: must be within +-3.40282347e+38 (a float32)"},
        {"T1", "shaft_in_torque_Nm scale=2 scale=3", "channel.T1: scale given twice"},
        {"T1", "shaft_in_torque_Nm gain=2",
         "channel.T1: unknown option 'gain=2' (expected scale=, offset=, min= or max=)"},
        {"T1", "shaft_in_torque_Nm scale", "unknown option 'scale'"},
        {"T1", "shaft_in_torque_Nm Scale=2", "unknown option 'Scale=2'"},
        {"T1", "shaft_in_torque_Nm housing_torque_Nm", "unknown option 'housing_torque_Nm'"},
        {"T1", "ignore scale=2", "channel.T1: an ignored channel takes no options, got 'scale=2'"},
        {"", "shaft_in_torque_Nm", "channel.: a rig channel name is 1 to 63 bytes"},
        {" T1", "shaft_in_torque_Nm", "a rig channel name"},
        {"T1 ", "shaft_in_torque_Nm", "a rig channel name"},
        {"T\x01", "shaft_in_torque_Nm", "a rig channel name"},
        {"T\xFF", "shaft_in_torque_Nm", "a rig channel name"},
        {"0123456789012345678901234567890123456789012345678901234567890123", "shaft_in_torque_Nm",
         "a rig channel name"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        why[0] = '\0';
        int rc = chanmap_add(m, cases[i][0], cases[i][1], why, sizeof why);
        if (rc != TD_EINVAL || !strstr(why, cases[i][2]))
            print_error("'%s' = '%s': got %d '%s', want '%s'\n", cases[i][0], cases[i][1], rc, why,
                        cases[i][2]);
        assert_int_equal(rc, TD_EINVAL);
        assert_non_null(strstr(why, cases[i][2]));
    }
    /* nothing of a refused entry is in the map */
    assert_int_equal(chanmap_count(m), FX_N_OURS);
    assert_null(chanmap_find(m, "T1", 2));
    /* a rig name given twice */
    assert_int_equal(chanmap_add(m, "T1", "shaft_in_torque_Nm", why, sizeof why), 0);
    assert_int_equal(chanmap_add(m, "T1", "shaft_out_torque_Nm", why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "channel.T1: given twice");
    assert_int_equal(chanmap_find(m, "T1", 2)->ch, FX_SHAFT_IN);
    /* an identity entry can be replaced once */
    assert_int_equal(chanmap_add(m, "tool_speed_rpm", "tool_speed_rpm scale=2", why, sizeof why),
                     0);
    assert_int_equal(chanmap_add(m, "tool_speed_rpm", "tool_speed_rpm", why, sizeof why),
                     TD_EINVAL);
    assert_int_equal(chanmap_add(NULL, "x", "ignore", why, sizeof why), TD_EINVAL);
    assert_int_equal(chanmap_add(m, NULL, "ignore", why, sizeof why), TD_EINVAL);
    assert_int_equal(chanmap_add(m, "x", NULL, why, sizeof why), TD_EINVAL);
    chanmap_destroy(m);
}

/* Many entries: the table grows, every name is still found, none is
 * confused with another (names that differ in one byte, at every length
 * around the 8-byte steps of the hash). */
static void test_many_entries(void **state)
{
    (void)state;
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    enum { N = 3000 };
    char name[64];
    for (int i = 0; i < N; i++) {
        int k = snprintf(name, sizeof name, "%d", i), len = 1 + i % 40;
        while (k < len) /* the number, then 'a' up to len bytes */
            name[k++] = 'a';
        name[k] = '\0';
        char spec[64];
        snprintf(spec, sizeof spec, "%s offset=%d", fx_ours[i % FX_N_OURS], i);
        assert_int_equal(chanmap_add(m, name, spec, why, sizeof why), 0);
    }
    assert_int_equal(chanmap_count(m), FX_N_OURS + N);
    for (int i = 0; i < chanmap_count(m); i++) {
        const chanmap_entry_t *e = chanmap_get(m, i);
        assert_ptr_equal(chanmap_find(m, e->rig, strlen(e->rig)), e);
        if (i >= FX_N_OURS) {
            assert_true(e->offset == i - FX_N_OURS);
            assert_int_equal(e->ch, (i - FX_N_OURS) % FX_N_OURS);
        }
        /* one byte changed: another name */
        char other[64];
        snprintf(other, sizeof other, "%s", e->rig);
        other[strlen(other) - 1] ^= 0x20;
        const chanmap_entry_t *o = chanmap_find(m, other, strlen(other));
        assert_true(o == NULL || strcmp(o->rig, other) == 0);
    }
    chanmap_destroy(m);
}

/* chanmap_format writes what chanmap_add reads back as the same entry. */
static void test_format_roundtrip(void **state)
{
    (void)state;
    char why[256];
    chanmap_t *m = fx_map();
    assert_non_null(m);
    assert_int_equal(
        chanmap_add(m, "odd", "damping_Nspm scale=0.1 offset=1e-300 min=-1.5e38", why, sizeof why),
        0);
    chanmap_t *again = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(again);
    int configured = 0;
    for (int i = 0; i < chanmap_count(m); i++) {
        const chanmap_entry_t *e = chanmap_get(m, i);
        if (!e->configured)
            continue;
        configured++;
        buf_t b = BUF_INIT;
        chanmap_format(m, e, &b);
        assert_int_equal(buf_error(&b), 0);
        assert_int_equal(chanmap_add(again, e->rig, buf_str(&b), why, sizeof why), 0);
        const chanmap_entry_t *f = chanmap_find(again, e->rig, strlen(e->rig));
        assert_non_null(f);
        assert_int_equal(f->ch, e->ch);
        assert_true(f->scale == e->scale && f->offset == e->offset);
        assert_true(f->min == e->min && f->max == e->max);
        buf_reset(&b);
    }
    assert_int_equal(configured, 6);
    buf_t b = BUF_INIT;
    chanmap_format(m, chanmap_find(m, "T1", 2), &b);
    assert_string_equal(buf_str(&b), "shaft_in_torque_Nm scale=1000 min=-20000 max=20000");
    buf_reset(&b);
    chanmap_format(m, chanmap_find(m, "rig_status", 10), &b);
    assert_string_equal(buf_str(&b), "ignore");
    buf_reset(&b);
    chanmap_format(m, chanmap_find(m, "motor_speed_rpm", 15), &b);
    assert_string_equal(buf_str(&b), "motor_speed_rpm");
    buf_reset(&b);
    chanmap_destroy(again);
    chanmap_destroy(m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_identity),     cmocka_unit_test(test_create_refuses),
        cmocka_unit_test(test_add_entries),  cmocka_unit_test(test_add_refuses),
        cmocka_unit_test(test_many_entries), cmocka_unit_test(test_format_roundtrip),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
