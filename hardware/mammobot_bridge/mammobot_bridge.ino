// MAMMOBOT OpenCM 9.04 C bridge: USB <-> Dynamixel bus, plus a virtual pressure device.
//
// Board: ROBOTIS OpenCM 9.04 C with the OpenCM 485 expansion board (Arduino IDE, "OpenCM9.04"
// board package). NOT COMPILED in the toolbox's environment (no Arduino toolchain there):
// compile and upload it with the Arduino IDE or arduino-cli before the bring-up (README.md).
//
// What it does
//   * Forwards every instruction packet from the host (USB CDC, "Serial") to the servo bus
//     (Serial3, direction pin 22 on the 485 board) and every byte from the bus back to USB, so
//     dynamixel-sdk on the host talks to the MX-64AR servos as through a U2D2.
//   * Answers PRESSURE_ID itself (never forwarded): a virtual Dynamixel whose registers are the
//     pressure regulator's set-point and the vent valve. Register map (same in both protocols;
//     mirrors mammobot_oc/hardware/control_table.py, PRESSURE_P1/PRESSURE_P2):
//        0 (2) model number 0x5052        R
//        2 (1) firmware version           R
//       10 (2) max pressure, 0.1 kPa abs  RW (never above HARD_MAX_X10)
//       12 (2) goal pressure, 0.1 kPa abs RW (clamped to max pressure)
//       14 (1) vent: 1 = valve to atmosphere, 0 = regulate      RW
//       15 (1) bridge watchdog, 10 ms units, 0 = off            RW
//       16 (2) present pressure, 0.1 kPa abs (regulator monitor) R
//       18 (1) status: bit0 vented, bit1 clamped, bit2 watchdog  R
//     Supported on it: PING, READ, WRITE, and SYNC_READ / BULK_READ that list only this ID.
//   * Watchdog: no host packet for the configured time -> vent and broadcast torque off.
//
// Hardware (see README.md): regulator analog input from PWM_PIN through an RC low-pass and an
// op-amp (the STM32F103 has no DAC: analogWrite is 8-bit PWM at 10 kHz); the regulator's
// monitor output (if present) into MONITOR_PIN through a divider; the 3-way solenoid valve on
// VALVE_PIN through a driver, wired so that the DE-ENERGISED valve vents (power loss vents).

#define DXL_PROTOCOL 2            // 1 or 2: must match bus.protocol in rig.yaml
#define DXL_BAUD 1000000          // must match bus.baud in rig.yaml and the servos
#define PRESSURE_ID 20            // must match pressure.id in rig.yaml
#define DXL_DIR_PIN 22            // 485 expansion board direction pin
#define PWM_PIN 6                 // regulator set-point (PWM -> RC -> op-amp -> 0..10 V)
#define MONITOR_PIN 3             // regulator monitor output (analog in, 12-bit)
#define VALVE_PIN 8               // HIGH: valve closed (pressurise); LOW: vent
#define HARD_MAX_X10 1500         // 150.0 kPa abs: the host can never command above this
#define ATM_X10 1013              // 101.3 kPa abs
#define REG_FULL_SCALE_X10 4000   // regulator range: 0..400.0 kPa GAUGE at full signal (set yours)
#define MONITOR_FULL_SCALE_X10 4000

#define BROADCAST_ID 0xFE
#define INST_PING 0x01
#define INST_READ 0x02
#define INST_WRITE 0x03
#define INST_SYNC_READ 0x82
#define INST_BULK_READ 0x92
#define INST_STATUS 0x55

static uint8_t mem[19];
static uint8_t rx[600];
static uint16_t rxLen = 0;
static uint32_t lastHostMs = 0;
static bool watchdogTripped = false;

static uint16_t get16(uint8_t a) { return mem[a] | (mem[a + 1] << 8); }
static void put16(uint8_t a, uint16_t v) { mem[a] = v & 0xFF; mem[a + 1] = v >> 8; }

// ------------------------------------------------------------------ outputs
static void applyOutputs() {
  bool vent = mem[14] != 0;
  uint16_t goal = get16(12);
  uint16_t maxp = get16(10);
  if (goal > maxp) { goal = maxp; put16(12, goal); mem[18] |= 2; }
  digitalWrite(VALVE_PIN, vent ? LOW : HIGH);
  int32_t gauge = vent ? 0 : (int32_t)goal - ATM_X10;
  if (gauge < 0) gauge = 0;
  analogWrite(PWM_PIN, (uint8_t)((gauge * 255L) / REG_FULL_SCALE_X10));
  if (vent) mem[18] |= 1; else mem[18] &= ~1;
}

static void updatePressureReading() {
  int32_t raw = analogRead(MONITOR_PIN);                   // 0..4095
  put16(16, (uint16_t)(ATM_X10 + (raw * MONITOR_FULL_SCALE_X10) / 4095));
}

// ------------------------------------------------------------------ checksums
static uint16_t crc16(const uint8_t *data, uint16_t n) {     // poly 0x8005, init 0, MSB first
  uint16_t crc = 0;
  for (uint16_t i = 0; i < n; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (uint8_t b = 0; b < 8; b++) crc = (crc & 0x8000) ? (crc << 1) ^ 0x8005 : (crc << 1);
  }
  return crc;
}

static void sendStatus(uint8_t error, const uint8_t *params, uint16_t n) {
  uint8_t out[64];
  uint16_t k = 0;
#if DXL_PROTOCOL == 1
  out[k++] = 0xFF; out[k++] = 0xFF; out[k++] = PRESSURE_ID; out[k++] = n + 2; out[k++] = error;
  uint8_t sum = PRESSURE_ID + n + 2 + error;
  for (uint16_t i = 0; i < n; i++) { out[k++] = params[i]; sum += params[i]; }
  out[k++] = ~sum;
#else
  // the register values never contain FF FF FD, so no byte stuffing is needed
  uint16_t len = n + 4;
  out[k++] = 0xFF; out[k++] = 0xFF; out[k++] = 0xFD; out[k++] = 0x00; out[k++] = PRESSURE_ID;
  out[k++] = len & 0xFF; out[k++] = len >> 8; out[k++] = INST_STATUS; out[k++] = error;
  for (uint16_t i = 0; i < n; i++) out[k++] = params[i];
  uint16_t crc = crc16(out, k);
  out[k++] = crc & 0xFF; out[k++] = crc >> 8;
#endif
  Serial.write(out, k);
}

// ------------------------------------------------------------------ the virtual device
static void readRegs(uint16_t addr, uint16_t n) {
  if (addr + n > sizeof(mem)) { sendStatus(DXL_PROTOCOL == 1 ? 8 : 7, 0, 0); return; }
  updatePressureReading();
  sendStatus(0, &mem[addr], n);
}

static void writeRegs(uint16_t addr, const uint8_t *data, uint16_t n) {
  if (addr < 10 || addr + n > 16) { sendStatus(DXL_PROTOCOL == 1 ? 8 : 7, 0, 0); return; }
  for (uint16_t i = 0; i < n; i++) mem[addr + i] = data[i];
  if (get16(10) > HARD_MAX_X10) put16(10, HARD_MAX_X10);
  if (addr <= 14 && addr + n > 12) { mem[18] &= ~4; watchdogTripped = false; }
  applyOutputs();
  sendStatus(0, 0, 0);
}

// inst, params (unstuffed: the host SDK does not stuff, and these params cannot contain FF FF FD)
static void handleLocal(uint8_t inst, const uint8_t *p, uint16_t n) {
#if DXL_PROTOCOL == 1
  if (inst == INST_PING) sendStatus(0, 0, 0);
  else if (inst == INST_READ && n == 2) readRegs(p[0], p[1]);
  else if (inst == INST_WRITE && n >= 2) writeRegs(p[0], p + 1, n - 1);
  else if (inst == INST_BULK_READ && n == 4) readRegs(p[3], p[1]);        // 00 len id addr
  else sendStatus(64, 0, 0);
#else
  if (inst == INST_PING) { uint8_t r[3] = {mem[0], mem[1], mem[2]}; sendStatus(0, r, 3); }
  else if (inst == INST_READ && n == 4) readRegs(p[0] | (p[1] << 8), p[2] | (p[3] << 8));
  else if (inst == INST_WRITE && n >= 3) writeRegs(p[0] | (p[1] << 8), p + 2, n - 2);
  else if (inst == INST_SYNC_READ && n == 5) readRegs(p[0] | (p[1] << 8), p[2] | (p[3] << 8));
  else if (inst == INST_BULK_READ && n == 5) readRegs(p[1] | (p[2] << 8), p[3] | (p[4] << 8));
  else sendStatus(2, 0, 0);
#endif
}

static void forwardToBus(const uint8_t *packet, uint16_t n) {
  digitalWrite(DXL_DIR_PIN, HIGH);
  Serial3.write(packet, n);
  Serial3.flush();                                         // wait for the last stop bit
  digitalWrite(DXL_DIR_PIN, LOW);
}

static void broadcastTorqueOff() {
#if DXL_PROTOCOL == 1
  uint8_t pkt[8] = {0xFF, 0xFF, BROADCAST_ID, 4, INST_WRITE, 24, 0, 0};
  pkt[7] = ~(uint8_t)(BROADCAST_ID + 4 + INST_WRITE + 24 + 0);
  forwardToBus(pkt, 8);
#else
  uint8_t pkt[13] = {0xFF, 0xFF, 0xFD, 0x00, BROADCAST_ID, 6, 0, INST_WRITE, 64, 0, 0, 0, 0};
  uint16_t crc = crc16(pkt, 11);
  pkt[11] = crc & 0xFF; pkt[12] = crc >> 8;
  forwardToBus(pkt, 13);
#endif
}

// Is a complete packet at the start of rx? Returns its length, 0 if incomplete, -1 if garbage.
static int32_t packetLength() {
#if DXL_PROTOCOL == 1
  if (rxLen < 4) return 0;
  if (rx[0] != 0xFF || rx[1] != 0xFF) return -1;
  uint16_t total = rx[3] + 4;
#else
  if (rxLen < 7) return 0;
  if (rx[0] != 0xFF || rx[1] != 0xFF || rx[2] != 0xFD || rx[3] != 0x00) return -1;
  uint16_t total = (rx[5] | (rx[6] << 8)) + 7;
#endif
  if (total > sizeof(rx)) return -1;
  return rxLen >= total ? (int32_t)total : 0;
}

static void handlePacket(const uint8_t *pkt, uint16_t n) {
#if DXL_PROTOCOL == 1
  uint8_t id = pkt[2], inst = pkt[4];
  const uint8_t *params = pkt + 5;
  uint16_t np = n - 6;
  bool mine = id == PRESSURE_ID || (id == BROADCAST_ID && inst == INST_BULK_READ && np == 4 &&
                                    params[2] == PRESSURE_ID);
#else
  uint8_t id = pkt[4], inst = pkt[7];
  const uint8_t *params = pkt + 8;
  uint16_t np = n - 10;
  bool mine = id == PRESSURE_ID ||
              (id == BROADCAST_ID && inst == INST_SYNC_READ && np == 5 && params[4] == PRESSURE_ID) ||
              (id == BROADCAST_ID && inst == INST_BULK_READ && np == 5 && params[0] == PRESSURE_ID);
#endif
  lastHostMs = millis();
  if (mine) handleLocal(inst, params, np);
  else forwardToBus(pkt, n);
}

void setup() {
  pinMode(DXL_DIR_PIN, OUTPUT);
  digitalWrite(DXL_DIR_PIN, LOW);
  pinMode(VALVE_PIN, OUTPUT);
  pinMode(PWM_PIN, PWM);
  pinMode(MONITOR_PIN, INPUT_ANALOG);
  put16(0, 0x5052);
  mem[2] = 1;
  put16(10, HARD_MAX_X10);
  put16(12, ATM_X10);
  mem[14] = 1;                                             // start vented
  mem[15] = 50;                                            // 500 ms until the host sets it
  applyOutputs();
  Serial.begin(DXL_BAUD);                                  // USB CDC: the rate is nominal
  Serial3.begin(DXL_BAUD);
  lastHostMs = millis();
}

void loop() {
  while (Serial.available() && rxLen < sizeof(rx)) rx[rxLen++] = Serial.read();
  for (;;) {
    int32_t n = packetLength();
    if (n == 0) break;
    if (n < 0) { memmove(rx, rx + 1, --rxLen); continue; }   // resynchronise on the header
    handlePacket(rx, (uint16_t)n);
    rxLen -= n;
    memmove(rx, rx + n, rxLen);
  }
  while (Serial3.available()) Serial.write(Serial3.read());  // servo status packets to the host
  if (mem[15] && !watchdogTripped && millis() - lastHostMs > 10UL * mem[15]) {
    mem[14] = 1;                                             // vent
    mem[18] |= 4;
    watchdogTripped = true;
    applyOutputs();
    broadcastTorqueOff();
  }
}
