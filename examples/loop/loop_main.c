/*
 * loop_main.c - software in the loop: the exported usmc_update() as the robot's 100 Hz loop.
 *
 * Reads one line per sample from stdin, "t sensor_0 ... sensor_{NSENS-1}", the readings of the
 * encoders (counts), the rate gyro (rad/s) and the accelerometer (m/s^2) in the order of
 * USMC_SENS_* in update.h, and answers with one line
 * "status duty_0 .. duty_{NU-1} estimate_0 .. estimate_{NEST-1} s_0 .. s_{NS-1}".
 * The estimator and controller state s is this program's, as on the robot.  On the robot the
 * same loop reads its sensors and writes the duties to the motor drivers instead of stdio.
 *
 *     cc -std=c99 -O2 update.c loop_main.c -lm -o loop_main
 */
#include <stdio.h>

#include "update.h"

int main(void)
{
    const double p[USMC_UPD_NP] = USMC_UPD_P_DEFAULT;
    double s[USMC_UPD_NS] = USMC_UPD_S0;
    double sensors[USMC_UPD_NSENS], duty[USMC_UPD_NU], estimate[USMC_UPD_NEST];
    double t;
    int i, status;

    while (scanf("%lf", &t) == 1) {
        for (i = 0; i < USMC_UPD_NSENS; ++i) {
            if (scanf("%lf", &sensors[i]) != 1) {
                fprintf(stderr, "loop_main: expected %d sensor values after t\n", USMC_UPD_NSENS);
                return 2;
            }
        }
        status = usmc_update(t, sensors, s, p, duty, s, estimate);
        printf("%d", status);
        for (i = 0; i < USMC_UPD_NU; ++i) printf(" %.17g", duty[i]);
        for (i = 0; i < USMC_UPD_NEST; ++i) printf(" %.17g", estimate[i]);
        for (i = 0; i < USMC_UPD_NS; ++i) printf(" %.17g", s[i]);
        printf("\n");
        fflush(stdout);
    }
    return 0;
}
