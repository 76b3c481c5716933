// Copyright 2026 The calib_ros Authors
// SPDX-License-Identifier: Apache-2.0

// Preloaded (LD_PRELOAD) into a node by test_ros_kill: every guard-condition trigger made off
// the main thread returns 0.3 s late. rclpy's signal thread triggers the executors' guard
// conditions one after another, so a clean-up that frees them while that thread is between
// two of them is caught every time, not once in forty runs of a loaded machine.

#define _GNU_SOURCE
#include <dlfcn.h>
#include <sys/syscall.h>
#include <unistd.h>

typedef int (*trigger_function)(void * guard_condition);

int rcl_trigger_guard_condition(void * guard_condition)
{
  static trigger_function trigger = NULL;
  if (trigger == NULL) {
    // librcl is loaded by rclpy's extension, not in the global scope: RTLD_NEXT misses it.
    void * rcl = dlopen("librcl.so", RTLD_NOLOAD | RTLD_LAZY);
    trigger = (trigger_function)dlsym(rcl, "rcl_trigger_guard_condition");
  }
  int ret = trigger(guard_condition);
  if (syscall(SYS_gettid) != getpid()) {
    usleep(300000);
  }
  return ret;
}
