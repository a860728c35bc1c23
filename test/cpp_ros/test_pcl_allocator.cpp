// gtest: point buffers that Debian's libpcl allocates are freed by our code (the occupancy
// mapper's ~pcl::PointCloud after CropBox and VoxelGrid), so our Eigen::aligned_allocator must
// free the way libpcl's allocates. libpcl is compiled without sanitizers: on glibc x86-64 its
// Eigen takes malloc as already 16-byte aligned (plain malloc/free). Eigen 3.4 turns that off
// under __SANITIZE_ADDRESS__, and our ASan build then freed libpcl's buffers with
// handmade_aligned_free, which reads a pointer 8 bytes before the block: the heap-buffer-overflow
// READ in ~pcl::PointCloud of issue 13 (a bogus free without ASan). CMakeLists.txt defines
// EIGEN_MALLOC_ALREADY_ALIGNED=1 in the sanitized build; under scripts/run_sanitizers.sh the last
// test here fails without it.
#include <gtest/gtest.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

TEST(PclAllocator, OurEigenTakesMallocAsAlignedAsLibpclDoes) {
  // libpcl (no sanitizer, SSE2, glibc) allocates with plain malloc; so must we, sanitized or not.
  EXPECT_EQ(EIGEN_MALLOC_ALREADY_ALIGNED, 1);
  EXPECT_EQ(EIGEN_DEFAULT_ALIGN_BYTES, 16) << "built with AVX (-march=native?): libpcl's Eigen aligns to 16";
}

TEST(PclAllocator, MallocIsSixteenByteAligned) {
  // The premise of EIGEN_MALLOC_ALREADY_ALIGNED=1, also under ASan's allocator.
  std::vector<void*> blocks;
  std::size_t misaligned = 0;
  for (std::size_t size = 1; size < 70000; size += size < 4096 ? 1 : 97) {
    void* p = std::malloc(size);
    ASSERT_NE(p, nullptr);
    misaligned += reinterpret_cast<std::uintptr_t>(p) % 16 != 0;
    blocks.push_back(p);
  }
  for (void* p : blocks) std::free(p);
  EXPECT_GT(blocks.size(), 4000u);
  EXPECT_EQ(misaligned, 0u);
}

TEST(PclAllocator, CloudsFilledByLibpclAreFreedHere) {
  Cloud line;  // 100 points 0.1 m apart on x, and one NaN
  for (int i = 0; i < 100; ++i) line.push_back(pcl::PointXYZ(0.1f * static_cast<float>(i), 0.0f, 0.0f));
  line.push_back(pcl::PointXYZ(std::nanf(""), 0.0f, 0.0f));
  line.is_dense = false;
  Cloud finite;
  pcl::Indices kept;
  pcl::removeNaNFromPointCloud(line, finite, kept);  // libpcl allocates finite.points
  ASSERT_EQ(finite.size(), 100u);
  {
    pcl::CropBox<pcl::PointXYZ> crop;  // drops x in [-1, 1.05]: keeps x = 1.1 .. 9.9
    crop.setInputCloud(finite.makeShared());
    crop.setMin(Eigen::Vector4f(-1.0f, -1.0f, -1.0f, 1.0f));
    crop.setMax(Eigen::Vector4f(1.05f, 1.0f, 1.0f, 1.0f));
    crop.setNegative(true);
    Cloud outside;
    crop.filter(outside);  // libpcl allocates outside.points
    ASSERT_EQ(outside.size(), 89u);
    EXPECT_NEAR(outside.front().x, 1.1f, 1e-5f);
  }  // ... and ~PointCloud frees them here
  {
    pcl::VoxelGrid<pcl::PointXYZ> voxel;  // 0.25 m leaves: 2 or 3 points each
    voxel.setInputCloud(finite.makeShared());
    voxel.setLeafSize(0.25f, 0.25f, 0.25f);
    Cloud down;
    voxel.filter(down);
    EXPECT_GE(down.size(), 39u);
    EXPECT_LE(down.size(), 41u);
    Cloud swapped;
    swapped.swap(down);  // the shell's pattern: the filtered cloud swapped into the working one
    EXPECT_TRUE(down.empty());
    EXPECT_GE(swapped.size(), 39u);
  }
}  // finite: freed here too

}  // namespace
