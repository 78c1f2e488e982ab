/* A stand-in for Kinova's USB command layer, for the tests: a MICO on a desk, simulated.
 *
 * It exports the functions robots/mico/kinova/sdk.py declares, with the structure layouts of
 * Kinova's headers (written here from the same documented layout, field by field), and
 * behaves like the arm's base as far as the backend can tell:
 *
 *   - a 100 Hz base cycle on its own clock (CLOCK_MONOTONIC, or a manual clock the tests
 *     set): each cycle takes one angular-velocity point from the trajectory FIFO and holds
 *     that velocity for the cycle; an empty FIFO means velocity zero (the arm stops);
 *   - velocities clamped to the MICO's speed limits, joints 2 and 3 held in their ranges;
 *   - readings: angles [deg], velocities [deg/s] reported at half their value as the
 *     firmware does, torques [Nm] and currents [A] that depend on the pose and the motion;
 *   - return codes: calls before InitAPI, before a device is active, or a trajectory before
 *     StartControlAPI fail as the headers name it; a full FIFO (points fed faster than
 *     100 Hz) makes SendBasicTrajectory fail with ERROR_OPERATION_INCOMPLETED.
 *
 * The Stub* functions steer it: failures on demand (one function or "*" for all: the USB
 * gone), calls that stall, a base that takes points slower, other devices, and counters.
 * Faults of the angle reading (StubFault, or KINOVASTUB_FAULT=kind:joint:after[:value] in
 * the environment, read at each reset) start at the after-th GetAngularPosition: nan, inf,
 * huge (1e30), frozen (the joint's reading stops changing while the joint moves), jump (the
 * reading jumps by value deg, 30 by default), block (that call blocks 2 s). Every point
 * accepted is kept with its time (StubPointValues), and written to the file named by
 * KINOVASTUB_POINTS if set, one line "t v1 .. v6" each, "fault t" where a fault starts;
 * KINOVASTUB_ANGLES="a1 .. a6" [deg] is the arm's pose at reset (home otherwise).
 * Built with -DSTUB_WITHOUT_GETANGULARCURRENT it lacks that function (a partial library).
 * Which code the real base returns for a full FIFO is not documented; this one is the stub's.
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define NO_ERROR_KINOVA 1
#define ERROR_NOT_INITIALIZED 1010
#define ERROR_OPERATION_INCOMPLETED 1016
#define ERROR_FUNCTION_NOT_ACCESSIBLE 1021
#define ERROR_INVALID_PARAM 2100
#define ERROR_API_NOT_INITIALIZED 2101
#define ANGULAR_VELOCITY 8
#define MAX_KINOVA_DEVICE 20
#define FIFO_SIZE 32
#define POINTS_KEPT 200000
#define CALL_LOG 4096

typedef struct { float Actuator1, Actuator2, Actuator3, Actuator4, Actuator5, Actuator6, Actuator7; } AngularInfo;
typedef struct { float Finger1, Finger2, Finger3; } FingersPosition;
typedef struct { float X, Y, Z, ThetaX, ThetaY, ThetaZ; } CartesianInfo;
typedef struct { AngularInfo Actuators; FingersPosition Fingers; } AngularPosition;
typedef struct {
    int Type; float Delay; CartesianInfo CartesianPosition; AngularInfo Actuators;
    int HandMode; FingersPosition Fingers;
} UserPosition;
typedef struct { float p[9]; } Limitation;
typedef struct { UserPosition Position; int LimitationsActive; int SynchroType; Limitation Limitations; } TrajectoryPoint;
typedef struct { unsigned int TrajectoryCount; float UsedPercentage; unsigned int MaxSize; } TrajectoryFIFO;
typedef struct {
    char SerialNumber[20]; char Model[20];
    int VersionMajor, VersionMinor, VersionRelease, DeviceType, DeviceID;
} KinovaDevice;

/* The sizes, for the tests to compare with the Python side's. */
int StubSizeof(const char *name) {
    if (!strcmp(name, "AngularInfo")) return sizeof(AngularInfo);
    if (!strcmp(name, "FingersPosition")) return sizeof(FingersPosition);
    if (!strcmp(name, "CartesianInfo")) return sizeof(CartesianInfo);
    if (!strcmp(name, "AngularPosition")) return sizeof(AngularPosition);
    if (!strcmp(name, "UserPosition")) return sizeof(UserPosition);
    if (!strcmp(name, "Limitation")) return sizeof(Limitation);
    if (!strcmp(name, "TrajectoryPoint")) return sizeof(TrajectoryPoint);
    if (!strcmp(name, "TrajectoryFIFO")) return sizeof(TrajectoryFIFO);
    if (!strcmp(name, "KinovaDevice")) return sizeof(KinovaDevice);
    return -1;
}

static const double HOME[6] = {275.29, 167.58, 57.41, 240.83, 82.84, 75.82};
static const double SPEED_LIMIT[6] = {36.0, 36.0, 36.0, 48.0, 48.0, 48.0};  /* [deg/s] */
static const double LOWER[6] = {-1e30, 50.0, 35.0, -1e30, -1e30, -1e30};
static const double UPPER[6] = {1e30, 310.0, 325.0, 1e30, 1e30, 1e30};
static const double CYCLE = 0.01;  /* the base's cycle [s] */

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static struct {
    int initialized, active, control, angular;
    double manual_time;  /* < 0: the monotonic clock */
    double next_cycle;   /* time of the next base cycle [s] */
    double consume_hz, consume_credit;
    double q[6], v[6];   /* [deg], [deg/s] */
    float fifo[FIFO_SIZE][6];
    int fifo_head, fifo_count;
    KinovaDevice devices[MAX_KINOVA_DEVICE];
    int device_count;
    char fail_name[64]; int fail_code, fail_times;
    double stall;        /* every call takes this long [s] */
    long points;         /* points accepted */
    double point_times[POINTS_KEPT];
    long refused;        /* points refused: FIFO full */
    float last_point[7];
    char log[CALL_LOG];
    char active_serial[20];
    int fault;           /* FAULT_* below */
    int fault_joint;     /* 0..5 */
    long fault_after, reads;
    double fault_value, frozen_at;
    long fault_point;    /* points accepted when the fault started; -1: none yet */
    float point_v[POINTS_KEPT][6];
    int inside, most_inside;  /* calls under way at once (a stalled call lets others in) */
} s;

enum { FAULT_NONE, FAULT_NAN, FAULT_INF, FAULT_HUGE, FAULT_FROZEN, FAULT_JUMP, FAULT_BLOCK };
static const char *FAULTS[] = {"none", "nan", "inf", "huge", "frozen", "jump", "block"};
static FILE *points_file;

static double raw_now(void) {
    if (s.manual_time >= 0) return s.manual_time;
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void add_device(const char *serial, int type) {
    if (s.device_count >= MAX_KINOVA_DEVICE) return;
    KinovaDevice *d = &s.devices[s.device_count++];
    memset(d, 0, sizeof *d);
    strncpy(d->SerialNumber, serial, sizeof d->SerialNumber - 1);
    strncpy(d->Model, type == 1 ? "MICO" : "JACO", sizeof d->Model - 1);
    d->VersionMajor = 6; d->VersionMinor = 2; d->VersionRelease = 5;
    d->DeviceType = type; d->DeviceID = s.device_count;
}

static int set_fault(const char *kind, int joint, long after, double value) {
    for (int k = 0; k < (int)(sizeof FAULTS / sizeof *FAULTS); k++)
        if (!strcmp(kind, FAULTS[k])) {
            s.fault = k; s.fault_joint = joint < 0 || joint > 5 ? 0 : joint;
            s.fault_after = after; s.fault_value = value; s.fault_point = -1;
            return 0;
        }
    return -1;
}

void StubReset(void) {
    pthread_mutex_lock(&lock);
    memset(&s, 0, sizeof s);
    s.manual_time = -1.0;
    s.consume_hz = 100.0;
    s.fault_point = -1;
    memcpy(s.q, HOME, sizeof s.q);
    add_device("PJ00000001030706", 1);
    s.next_cycle = raw_now() + CYCLE;
    const char *fault = getenv("KINOVASTUB_FAULT");
    if (fault && *fault) {  /* kind:joint:after[:value] */
        char kind[16] = {0}; int joint = 0; long after = 0; double value = 30.0;
        if (sscanf(fault, "%15[a-z]:%d:%ld:%lf", kind, &joint, &after, &value) >= 3) set_fault(kind, joint, after, value);
    }
    const char *angles = getenv("KINOVASTUB_ANGLES");  /* the arm's pose at power-on [deg] */
    if (angles && *angles) sscanf(angles, "%lf %lf %lf %lf %lf %lf", &s.q[0], &s.q[1], &s.q[2], &s.q[3], &s.q[4], &s.q[5]);
    const char *path = getenv("KINOVASTUB_POINTS");
    if (path && *path && !points_file) points_file = fopen(path, "w");
    pthread_mutex_unlock(&lock);
}

__attribute__((constructor)) static void init(void) { StubReset(); }

/* The base's cycles due by now: take points, move the joints. */
static void run_base(void) {
    double now = raw_now();
    int i, cycles = 0;
    while (s.next_cycle <= now && cycles < 100000) {
        s.next_cycle += CYCLE;
        cycles++;
        s.consume_credit += s.consume_hz * CYCLE;
        if (s.fifo_count > 0 && s.consume_credit >= 1.0 - 1e-9) {
            s.consume_credit -= 1.0;
            for (i = 0; i < 6; i++) s.v[i] = s.fifo[s.fifo_head][i];
            s.fifo_head = (s.fifo_head + 1) % FIFO_SIZE;
            s.fifo_count--;
        } else {
            if (s.consume_credit > 1.0) s.consume_credit = 1.0;
            for (i = 0; i < 6; i++) s.v[i] = 0.0;
        }
        for (i = 0; i < 6; i++) {  /* a joint stops at its range's end (or where it is, if beyond) */
            double q = s.q[i] + s.v[i] * CYCLE;
            if (s.v[i] < 0 && q < LOWER[i]) { q = s.q[i] < LOWER[i] ? s.q[i] : LOWER[i]; s.v[i] = 0.0; }
            if (s.v[i] > 0 && q > UPPER[i]) { q = s.q[i] > UPPER[i] ? s.q[i] : UPPER[i]; s.v[i] = 0.0; }
            s.q[i] = q;
        }
    }
    if (s.next_cycle <= now) s.next_cycle = now + CYCLE;  /* a clock jump: no burst */
}

static void stall(double seconds) {
    if (seconds <= 0) return;
    if (s.manual_time >= 0) { s.manual_time += seconds; return; }
    struct timespec ts = {(time_t)seconds, (long)((seconds - (time_t)seconds) * 1e9)};
    pthread_mutex_unlock(&lock);
    nanosleep(&ts, NULL);
    pthread_mutex_lock(&lock);
}

/* Every exported call starts here: log, stall, injected failure, the base's cycles. */
static int enter(const char *name, int needs_init, int needs_device) {
    size_t used = strlen(s.log), len = strlen(name);
    if (used + len + 2 >= CALL_LOG) {  /* keep the newest half, from a whole name on */
        char *keep = strchr(s.log + CALL_LOG / 2, ',');
        used = keep ? strlen(keep + 1) : 0;
        memmove(s.log, keep ? keep + 1 : s.log, used + 1);
    }
    memcpy(s.log + used, name, len); s.log[used + len] = ','; s.log[used + len + 1] = 0;
    if (++s.inside > s.most_inside) s.most_inside = s.inside;
    stall(s.stall);
    run_base();
    if (s.fail_times != 0 && (!strcmp(s.fail_name, "*") || !strcmp(s.fail_name, name))) {
        if (s.fail_times > 0) s.fail_times--;
        return s.fail_code;
    }
    if (needs_init && !s.initialized) return ERROR_API_NOT_INITIALIZED;
    if (needs_device && !s.active) return ERROR_NOT_INITIALIZED;
    return NO_ERROR_KINOVA;
}

#define ENTER(name, init, device) pthread_mutex_lock(&lock); int rc = enter(name, init, device); \
    if (rc != NO_ERROR_KINOVA) { s.inside--; pthread_mutex_unlock(&lock); return rc; }
#define LEAVE(code) s.inside--; pthread_mutex_unlock(&lock); return code;

int GetAPIVersion(int v[3]) { ENTER("GetAPIVersion", 0, 0) v[0] = 5; v[1] = 2; v[2] = 0; LEAVE(NO_ERROR_KINOVA) }
int InitAPI(void) { ENTER("InitAPI", 0, 0) s.initialized = 1; LEAVE(NO_ERROR_KINOVA) }
int CloseAPI(void) { ENTER("CloseAPI", 1, 0) s.initialized = s.active = s.control = s.angular = 0; LEAVE(NO_ERROR_KINOVA) }
int RefresDevicesList(void) { ENTER("RefresDevicesList", 1, 0) LEAVE(NO_ERROR_KINOVA) }

int GetDevices(KinovaDevice list[MAX_KINOVA_DEVICE], int *result) {
    pthread_mutex_lock(&lock);
    int rc = enter("GetDevices", 1, 0);
    *result = rc;
    if (rc != NO_ERROR_KINOVA) { s.inside--; pthread_mutex_unlock(&lock); return 0; }
    memcpy(list, s.devices, s.device_count * sizeof(KinovaDevice));
    LEAVE(s.device_count)
}

int SetActiveDevice(KinovaDevice device) {
    ENTER("SetActiveDevice", 1, 0)
    for (int i = 0; i < s.device_count; i++)
        if (!strncmp(s.devices[i].SerialNumber, device.SerialNumber, sizeof device.SerialNumber)) {
            s.active = 1;
            memcpy(s.active_serial, device.SerialNumber, sizeof s.active_serial);
            LEAVE(NO_ERROR_KINOVA)
        }
    LEAVE(ERROR_INVALID_PARAM)
}

int StartControlAPI(void) { ENTER("StartControlAPI", 1, 1) s.control = 1; LEAVE(NO_ERROR_KINOVA) }
int StopControlAPI(void) { ENTER("StopControlAPI", 1, 1) s.control = 0; LEAVE(NO_ERROR_KINOVA) }
int SetAngularControl(void) { ENTER("SetAngularControl", 1, 1) s.angular = 1; LEAVE(NO_ERROR_KINOVA) }
int EraseAllTrajectories(void) { ENTER("EraseAllTrajectories", 1, 1) s.fifo_count = 0; LEAVE(NO_ERROR_KINOVA) }

static void fill(AngularPosition *out, double (*f)(int)) {
    memset(out, 0, sizeof *out);
    float *a = &out->Actuators.Actuator1;
    for (int i = 0; i < 6; i++) a[i] = (float)f(i);
}
static double angle(int i) { return s.q[i]; }
static double half_velocity(int i) { return 0.5 * s.v[i]; }
/* Gravity on the shoulder and elbow, a little on the wrist, and friction: pose and motion. */
static double torque(int i) {
    static const double gravity[6] = {0.0, 9.0, 4.0, 0.5, 0.5, 0.1};
    double rad = s.q[i] * M_PI / 180.0;
    return gravity[i] * sin(rad) + 0.02 * s.v[i];
}
#ifndef STUB_WITHOUT_GETANGULARCURRENT
static double current(int i) { return 0.1 + 0.08 * fabs(torque(i)) + 0.005 * fabs(s.v[i]); }
int GetAngularCurrent(AngularPosition *r) { ENTER("GetAngularCurrent", 1, 1) fill(r, current); LEAVE(NO_ERROR_KINOVA) }
#endif

/* The angle reading, with the fault injected from the after-th read on. */
static void faulty_angles(AngularPosition *r) {
    fill(r, angle);
    s.reads++;
    if (s.fault == FAULT_NONE || s.reads < s.fault_after) return;
    float *a = &r->Actuators.Actuator1;
    int j = s.fault_joint;
    if (s.fault_point < 0) {
        s.fault_point = s.points;
        s.frozen_at = a[j];
        if (points_file) { fprintf(points_file, "fault %.6f\n", raw_now()); fflush(points_file); }
        if (s.fault == FAULT_BLOCK) stall(2.0);
    }
    switch (s.fault) {
    case FAULT_NAN: a[j] = NAN; break;
    case FAULT_INF: a[j] = INFINITY; break;
    case FAULT_HUGE: a[j] = 1e30f; break;
    case FAULT_FROZEN: a[j] = (float)s.frozen_at; break;
    case FAULT_JUMP: a[j] += (float)s.fault_value; break;
    }
}

int GetAngularPosition(AngularPosition *r) { ENTER("GetAngularPosition", 1, 1) faulty_angles(r); LEAVE(NO_ERROR_KINOVA) }
int GetAngularVelocity(AngularPosition *r) { ENTER("GetAngularVelocity", 1, 1) fill(r, half_velocity); LEAVE(NO_ERROR_KINOVA) }
int GetAngularForce(AngularPosition *r) { ENTER("GetAngularForce", 1, 1) fill(r, torque); LEAVE(NO_ERROR_KINOVA) }

int GetGlobalTrajectoryInfo(TrajectoryFIFO *r) {
    ENTER("GetGlobalTrajectoryInfo", 1, 1)
    r->TrajectoryCount = s.fifo_count;
    r->MaxSize = FIFO_SIZE;
    r->UsedPercentage = 100.0f * s.fifo_count / FIFO_SIZE;
    LEAVE(NO_ERROR_KINOVA)
}

int SendBasicTrajectory(TrajectoryPoint point) {
    ENTER("SendBasicTrajectory", 1, 1)
    if (!s.control) { LEAVE(ERROR_FUNCTION_NOT_ACCESSIBLE) }
    if (point.Position.Type != ANGULAR_VELOCITY) { LEAVE(ERROR_INVALID_PARAM) }
    if (s.fifo_count >= FIFO_SIZE) { s.refused++; LEAVE(ERROR_OPERATION_INCOMPLETED) }
    const float *a = &point.Position.Actuators.Actuator1;
    int slot = (s.fifo_head + s.fifo_count) % FIFO_SIZE;
    for (int i = 0; i < 6; i++) {
        double v = a[i];
        if (v > SPEED_LIMIT[i]) v = SPEED_LIMIT[i];
        if (v < -SPEED_LIMIT[i]) v = -SPEED_LIMIT[i];
        s.fifo[slot][i] = (float)v;
    }
    for (int i = 0; i < 7; i++) s.last_point[i] = a[i];
    s.fifo_count++;
    if (s.points < POINTS_KEPT) {
        s.point_times[s.points] = raw_now();
        for (int i = 0; i < 6; i++) s.point_v[s.points][i] = a[i];
    }
    if (points_file) {
        fprintf(points_file, "%.6f %g %g %g %g %g %g\n", raw_now(), a[0], a[1], a[2], a[3], a[4], a[5]);
        fflush(points_file);
    }
    s.points++;
    LEAVE(NO_ERROR_KINOVA)
}

/* Steering and counters, for the tests. */
void StubSetTime(double t) { pthread_mutex_lock(&lock); int was_manual = s.manual_time >= 0; s.manual_time = t; if (!was_manual) s.next_cycle = raw_now() + CYCLE; pthread_mutex_unlock(&lock); }
double StubTime(void) { pthread_mutex_lock(&lock); double t = raw_now(); pthread_mutex_unlock(&lock); return t; }
void StubFail(const char *name, int code, int times) {
    pthread_mutex_lock(&lock);
    strncpy(s.fail_name, name, sizeof s.fail_name - 1); s.fail_code = code; s.fail_times = times;
    pthread_mutex_unlock(&lock);
}
void StubStall(double seconds) { pthread_mutex_lock(&lock); s.stall = seconds; pthread_mutex_unlock(&lock); }
void StubConsumeHz(double hz) { pthread_mutex_lock(&lock); s.consume_hz = hz; pthread_mutex_unlock(&lock); }
void StubClearDevices(void) { pthread_mutex_lock(&lock); s.device_count = 0; pthread_mutex_unlock(&lock); }
void StubAddDevice(const char *serial, int type) { pthread_mutex_lock(&lock); add_device(serial, type); pthread_mutex_unlock(&lock); }
void StubSetAngles(const double deg[6]) { pthread_mutex_lock(&lock); memcpy(s.q, deg, sizeof s.q); pthread_mutex_unlock(&lock); }
void StubAngles(double deg[6]) { pthread_mutex_lock(&lock); run_base(); memcpy(deg, s.q, sizeof s.q); pthread_mutex_unlock(&lock); }
void StubLastPoint(double out[7]) { pthread_mutex_lock(&lock); for (int i = 0; i < 7; i++) out[i] = s.last_point[i]; pthread_mutex_unlock(&lock); }
long StubPoints(void) { return s.points; }
long StubRefused(void) { return s.refused; }
int StubFifoCount(void) { return s.fifo_count; }
int StubState(void) { return s.initialized | s.active << 1 | s.control << 2 | s.angular << 3; }
long StubPointTimes(double *out, long max) {
    pthread_mutex_lock(&lock);
    long n = s.points < POINTS_KEPT ? s.points : POINTS_KEPT;
    if (n > max) n = max;
    memcpy(out, s.point_times, n * sizeof(double));
    pthread_mutex_unlock(&lock);
    return n;
}
void StubCallLog(char *out, int size) {
    pthread_mutex_lock(&lock);
    strncpy(out, s.log, size - 1); out[size - 1] = 0;
    pthread_mutex_unlock(&lock);
}
void StubClearLog(void) { pthread_mutex_lock(&lock); s.log[0] = 0; pthread_mutex_unlock(&lock); }
void StubActiveSerial(char out[21]) { pthread_mutex_lock(&lock); memcpy(out, s.active_serial, 20); out[20] = 0; pthread_mutex_unlock(&lock); }
int StubFault(const char *kind, int joint, long after, double value) {
    pthread_mutex_lock(&lock); int rc = set_fault(kind, joint, after, value); pthread_mutex_unlock(&lock); return rc;
}
long StubFaultPoint(void) { return s.fault_point; }
long StubPointValues(float *out, long max) {
    pthread_mutex_lock(&lock);
    long n = s.points < POINTS_KEPT ? s.points : POINTS_KEPT;
    if (n > max) n = max;
    memcpy(out, s.point_v, n * 6 * sizeof(float));
    pthread_mutex_unlock(&lock);
    return n;
}
int StubMostInside(void) { return s.most_inside; }
