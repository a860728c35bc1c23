// The one way segue's C++ ROS shells read rosparam: each field by its own name into a struct
// field that already holds its default (the struct's default is the only default), and unknown
// private parameters reported as an error instead of falling back silently (STYLE.md #6).
#pragma once

#include <ros/node_handle.h>

#include <algorithm>
#include <array>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace segue {

//! Reads parameters by name into fields that already hold their defaults; remembers the names.
class ParamReader {
 public:
  explicit ParamReader(const ros::NodeHandle& pnh) : pnh_(pnh) {}

  template <typename T>
  void get(const std::string& name, T& field) {
    known_.insert(name);
    if (pnh_.hasParam(name) && !pnh_.getParam(name, field)) {
      throw std::invalid_argument(pnh_.resolveName(name) + ": parameter has the wrong type");
    }
  }

  void get(const std::string& name, std::array<double, 3>& field) {
    std::vector<double> v(field.begin(), field.end());
    get(name, v);
    if (v.size() != 3) throw std::invalid_argument(pnh_.resolveName(name) + ": expected [x, y, z]");
    std::copy(v.begin(), v.end(), field.begin());
  }

  //! Private parameters that no field reads (typos).
  std::vector<std::string> unknown() const {
    std::vector<std::string> all, out;
    pnh_.getParamNames(all);
    const std::string prefix = pnh_.getNamespace() + "/";
    for (const std::string& full : all) {
      if (full.compare(0, prefix.size(), prefix) != 0) continue;
      const std::string name = full.substr(prefix.size(), full.find('/', prefix.size()) - prefix.size());
      if (!known_.count(name) && std::find(out.begin(), out.end(), name) == out.end()) out.push_back(name);
    }
    return out;
  }

  //! Throws std::invalid_argument listing unknown private parameters and the valid names.
  void throwOnUnknown() const {
    const std::vector<std::string> bad = unknown();
    if (bad.empty()) return;
    std::ostringstream os;
    os << "unknown parameter(s) under " << pnh_.getNamespace() << ":";
    for (const auto& n : bad) os << " " << n;
    os << "; valid:";
    for (const auto& n : known_) os << " " << n;
    throw std::invalid_argument(os.str());
  }

  const std::set<std::string>& known() const { return known_; }

 private:
  const ros::NodeHandle& pnh_;
  std::set<std::string> known_;
};

}  // namespace segue
