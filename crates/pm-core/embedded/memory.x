/* QEMU's mps2-an386 (Cortex-M4) and mps2-an500 (Cortex-M7) boards: 4 MiB
   of ZBT SSRAM1 at 0 (code), 4 MiB of SSRAM2/3 at 0x2000_0000 (data). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
