/* The channel table (common/frame.h): names and units from one table, and
 * the lookup by name. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "common/frame.h"

static void test_table(void **state)
{
    (void)state;
    assert_int_equal(FRAME_N_CHANNELS, 11);
    assert_string_equal(frame_channel_names[FRAME_CH_motor_speed_rpm], "motor_speed_rpm");
    assert_string_equal(frame_channel_units[FRAME_CH_motor_speed_rpm], "rpm");
    assert_string_equal(frame_channel_units[FRAME_CH_damping_Nspm], "N s/m");
    for (int i = 0; i < FRAME_N_CHANNELS; i++) {
        assert_int_equal(frame_channel_index(frame_channel_names[i]), i);
        for (int j = 0; j < i; j++)
            assert_string_not_equal(frame_channel_names[i], frame_channel_names[j]);
    }
    assert_int_equal(frame_channel_index("nope"), -1);
    assert_int_equal(frame_channel_index(""), -1);
    assert_int_equal(frame_channel_index(NULL), -1);
    assert_int_equal(frame_channel_index("motor_speed_rpm "), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_table)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
